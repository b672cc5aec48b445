"""Kinematics of the working head: tip <-> pose <-> rod lengths, Jacobians, workspace."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .kernel import HeadKernel, Vec, solve3
from .params import MachineParams
from .validate import FloatArray, vec3

__all__ = ['Kinematics', 'WorkspaceError']

#: Round-off allowance at the workspace's boundary [m, rad].
BOUNDARY_TOLERANCE = 1.0e-9


class WorkspaceError(ValueError):
    """A pose, tip position or set of rod lengths is outside the workspace or singular."""


class Kinematics:
    """Closed-form and iterative kinematics of one machine (pose = alpha, beta, zp).

    The forward solution (rod lengths -> pose) is a Newton-Raphson iteration seeded from
    the previous solution, so one instance should follow one motion.
    """

    def __init__(self, params: MachineParams) -> None:
        self.params = params
        self.kernel = HeadKernel(params)
        self._last_pose: Vec = (0.0, 0.0, params.home_zp_m)

    def home_pose(self) -> FloatArray:
        """The home pose (0, 0, home_zp) [rad, rad, m]."""
        return np.array([0.0, 0.0, self.params.home_zp_m])

    # -- workspace --------------------------------------------------------------------------

    def workspace_violation(self, pose: Any) -> str | None:
        """Describe the first workspace limit ``pose`` violates, or None when inside."""
        a, b, z = vec3(pose, 'pose').tolist()
        return self._violation(a, b, z)

    def _violation(self, a: float, b: float, z: float) -> str | None:
        p = self.params
        eps = BOUNDARY_TOLERANCE
        if abs(a) > p.tilt_max_rad + eps:
            return f'alpha = {a:.6g} rad exceeds tilt_max_rad = {p.tilt_max_rad}'
        if abs(b) > p.tilt_max_rad + eps:
            return f'beta = {b:.6g} rad exceeds tilt_max_rad = {p.tilt_max_rad}'
        if not p.zp_min_m - eps <= z <= p.zp_max_m + eps:
            return f'zp = {z:.6g} m outside [{p.zp_min_m}, {p.zp_max_m}] m'
        lengths, _, _ = self.kernel.rod_lengths(a, b, z)
        for i, ln in enumerate(lengths, start=1):
            if not p.rod_length_min_m - eps <= ln <= p.rod_length_max_m + eps:
                return (f'rod {i} length {ln:.6g} m outside stroke '
                        f'[{p.rod_length_min_m}, {p.rod_length_max_m}] m')
        return None

    def check_pose(self, pose: Any) -> FloatArray:
        """Return ``pose`` as an array, or raise WorkspaceError naming the violated limit."""
        arr = vec3(pose, 'pose')
        why = self.workspace_violation(arr)
        if why is not None:
            raise WorkspaceError(f'pose outside the workspace: {why}')
        return arr

    # -- tip <-> pose -----------------------------------------------------------------------

    def tip_to_pose(self, tip: Any, check: bool = True) -> FloatArray:
        """Pose (alpha, beta, zp) that puts the tool tip at ``tip`` in base_link [m].

        Raises:
            ValueError: ``tip`` is not a finite 3-vector.
            WorkspaceError: the tip is no further than the tool length from A1, or (with
                ``check``) the pose is outside the workspace.
        """
        tx, ty, tz = vec3(tip, 'tip').tolist()
        return np.array(self._tip_to_pose(tx, ty, tz, check))

    def _tip_to_pose(self, tx: float, ty: float, tz: float, check: bool) -> Vec:
        dist = math.sqrt(tx * tx + ty * ty + tz * tz)
        zp = dist - self.params.tool_length_m
        if zp <= 0.0:
            raise WorkspaceError(f'tip {[tx, ty, tz]} is within the tool length '
                                 f'{self.params.tool_length_m} m of A1: unreachable')
        ux, uy, uz = -tx / dist, -ty / dist, -tz / dist
        if uz <= 0.0:
            raise WorkspaceError(f'tip {[tx, ty, tz]} is not below the static platform')
        a, b = math.atan2(-uy, uz), math.asin(max(-1.0, min(1.0, ux)))
        if check:
            why = self._violation(a, b, zp)
            if why is not None:
                raise WorkspaceError(f'pose outside the workspace: {why}')
        return (a, b, zp)

    def pose_to_tip(self, pose: Any) -> FloatArray:
        """Tool tip position in base_link [m] for ``pose``."""
        a, b, z = vec3(pose, 'pose').tolist()
        return np.array(self.kernel.tip(a, b, z))

    def tip_jacobian(self, pose: Any) -> FloatArray:
        """J_T with tip velocity = J_T @ pose rate [m/rad, m/rad, 1]."""
        a, b, z = vec3(pose, 'pose').tolist()
        _, cols, _ = self.kernel.tip_motion(a, b, z, 0.0, 0.0, 0.0)
        return np.array(cols).T

    def pose_motion_from_tip(self, tip: Any, tip_velocity: Any, tip_acceleration: Any,
                             check: bool = True) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Pose, pose rate and pose acceleration for a tip position, velocity, acceleration.

        Args:
            tip: tip position [m]; tip_velocity [m/s]; tip_acceleration [m/s^2]; all base_link.
            check: raise WorkspaceError when the pose is outside the workspace.
        """
        t = vec3(tip, 'tip').tolist()
        v = vec3(tip_velocity, 'tip_velocity').tolist()
        acc = vec3(tip_acceleration, 'tip_acceleration').tolist()
        pose, rate, pacc = self._pose_motion(t, v, acc, check)
        return np.array(pose), np.array(rate), np.array(pacc)

    def _pose_motion(self, tip: Vec, vel: Vec, acc: Vec, check: bool) -> tuple[Vec, Vec, Vec]:
        a, b, z = self._tip_to_pose(tip[0], tip[1], tip[2], check)
        _, cols, _ = self.kernel.tip_motion(a, b, z, 0.0, 0.0, 0.0)
        c0, c1, c2 = cols
        rows = [(c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2])]
        rate = solve3(rows, vel[0], vel[1], vel[2])
        if rate is None:
            raise WorkspaceError(f'tip Jacobian singular at pose {[a, b, z]}')
        _, _, bias = self.kernel.tip_motion(a, b, z, rate[0], rate[1], rate[2])
        pacc = solve3(rows, acc[0] - bias[0], acc[1] - bias[1], acc[2] - bias[2])
        assert pacc is not None  # same matrix as for the rate
        return (a, b, z), rate, pacc

    # -- many tips at once (the planner's checks) -------------------------------------------

    def poses_of_tips(self, tips: Any) -> FloatArray:
        """Poses (alpha, beta, zp) of the (N, 3) tip positions ``tips`` [m] (no checks).

        The same closed form as :meth:`tip_to_pose`, on arrays; a tip that is not below
        the static platform, beyond the tool length, gives NaN.
        """
        t = np.asarray(tips, dtype=float)
        dist = np.sqrt(np.sum(t * t, axis=1))
        with np.errstate(invalid='ignore', divide='ignore'):
            u = -t / dist[:, None]
            out = np.column_stack((np.arctan2(-u[:, 1], u[:, 2]),
                                   np.arcsin(np.clip(u[:, 0], -1.0, 1.0)),
                                   dist - self.params.tool_length_m))
        out[(u[:, 2] <= 0.0) | (out[:, 2] <= 0.0)] = np.nan
        return out

    def rod_lengths_of_poses(self, poses: Any) -> FloatArray:
        """Rod lengths (N, 3) [m] of the (N, 3) poses, as :meth:`rod_lengths` on arrays."""
        x = np.asarray(poses, dtype=float)
        sa, ca, sb, cb = np.sin(x[:, 0]), np.cos(x[:, 0]), np.sin(x[:, 1]), np.cos(x[:, 1])
        z = x[:, 2]
        out = np.empty_like(x)
        for i, (bx, by, px, py) in enumerate(self.kernel.joints):
            wy = px * sa * sb + py * ca + z * sa * cb
            wz = py * sa - px * ca * sb - z * ca * cb
            dx, dy = px * cb - z * sb - bx, wy - by
            out[:, i] = np.sqrt(dx * dx + dy * dy + wz * wz)
        return out

    def workspace_violations(self, poses: Any) -> FloatArray:
        """(N,) booleans: the pose is outside the workspace (or NaN), as :meth:`check_pose`."""
        x = np.asarray(poses, dtype=float)
        p, eps = self.params, BOUNDARY_TOLERANCE
        with np.errstate(invalid='ignore'):
            lengths = self.rod_lengths_of_poses(x)
            bad = ~np.all(np.isfinite(x), axis=1)
            bad |= np.any(np.abs(x[:, :2]) > p.tilt_max_rad + eps, axis=1)
            bad |= (x[:, 2] < p.zp_min_m - eps) | (x[:, 2] > p.zp_max_m + eps)
            bad |= np.any((lengths < p.rod_length_min_m - eps)
                          | (lengths > p.rod_length_max_m + eps), axis=1)
        return np.asarray(bad, dtype=bool)

    # -- pose <-> rod lengths ---------------------------------------------------------------

    def rod_lengths(self, pose: Any, check: bool = False) -> FloatArray:
        """Rod lengths |P + R b_i - B_i| [m] for ``pose`` (closed form).

        Raises:
            WorkspaceError: with ``check``, the pose is outside the workspace.
        """
        arr = self.check_pose(pose) if check else vec3(pose, 'pose')
        lengths, _, _ = self.kernel.rod_lengths(*arr.tolist())
        return np.array(lengths)

    def rod_jacobian(self, pose: Any) -> FloatArray:
        """J_L with rod rates = J_L @ pose rate [m/rad, m/rad, 1]."""
        _, rows, _ = self.kernel.rod_lengths(*vec3(pose, 'pose').tolist())
        return np.array(rows)

    def rod_motion(self, pose: Any, pose_rate: Any, pose_acceleration: Any
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Rod lengths [m], rates [m/s] and accelerations [m/s^2] for a pose motion."""
        x = vec3(pose, 'pose').tolist()
        v = vec3(pose_rate, 'pose_rate').tolist()
        acc = vec3(pose_acceleration, 'pose_acceleration').tolist()
        lengths, rates, accels = self._rod_motion(x, v, acc)
        return np.array(lengths), np.array(rates), np.array(accels)

    def _rod_motion(self, x: Vec, v: Vec, acc: Vec) -> tuple[Vec, Vec, Vec]:
        lengths, rows, rates, bias = self.kernel.rod_motion(x[0], x[1], x[2], v[0], v[1], v[2])
        a0, a1, a2 = acc
        accels = tuple(r[0] * a0 + r[1] * a1 + r[2] * a2 + bk
                       for r, bk in zip(rows, bias, strict=True))
        return ((lengths[0], lengths[1], lengths[2]), (rates[0], rates[1], rates[2]),
                accels)  # type: ignore[return-value]

    def rod_motion_from_tip(self, tip: Any, tip_velocity: Any, tip_acceleration: Any,
                            check: bool = True) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Rod lengths, rates and accelerations that move the tip as given (the reference)."""
        lengths, rates, accels = self.rod_motion_from_tip_values(
            tuple(vec3(tip, 'tip').tolist()),
            tuple(vec3(tip_velocity, 'tip_velocity').tolist()),
            tuple(vec3(tip_acceleration, 'tip_acceleration').tolist()),
            check)
        return np.array(lengths), np.array(rates), np.array(accels)

    def rod_motion_from_tip_values(self, tip: Vec, tip_velocity: Vec, tip_acceleration: Vec,
                                   check: bool = True) -> tuple[Vec, Vec, Vec]:
        """:meth:`rod_motion_from_tip` on plain floats (no checks of the inputs' values).

        The inverse kinematics node's hot path: the caller has checked that every value is
        finite. Same arithmetic as :meth:`rod_motion_from_tip`, bit for bit.

        Raises:
            WorkspaceError: the tip is unreachable (or, with ``check``, the pose is outside
                the workspace), or the tip Jacobian is singular.
        """
        pose, rate, pacc = self._pose_motion(tip, tip_velocity, tip_acceleration, check)
        return self._rod_motion(pose, rate, pacc)

    def pose_from_rod_lengths(self, lengths: Any, seed: Any = None, tol: float = 1.0e-13,
                              max_iter: int = 30, check: bool = True) -> FloatArray:
        """Forward kinematics: the pose with these rod lengths [m] (Newton-Raphson).

        Args:
            lengths: rod lengths L1..L3 [m].
            seed: start pose; None starts from this instance's previous solution.
            tol: convergence bound on the rod-length residual [m].
            max_iter: iteration bound.
            check: raise WorkspaceError when the lengths or the pose are outside the
                workspace (the plant's end stops may be penetrated without it).

        Raises:
            ValueError: ``lengths`` or ``seed`` is not a finite 3-vector.
            WorkspaceError: outside the stroke, near a singularity, or no convergence.
        """
        target = vec3(lengths, 'lengths')
        p = self.params
        if check:
            for i, ln in enumerate(target, start=1):
                if not p.rod_length_min_m - BOUNDARY_TOLERANCE <= ln \
                        <= p.rod_length_max_m + BOUNDARY_TOLERANCE:
                    raise WorkspaceError(f'rod {i} length {ln:.6g} m outside stroke '
                                         f'[{p.rod_length_min_m}, {p.rod_length_max_m}] m')
        start = self._last_pose if seed is None else tuple(vec3(seed, 'seed').tolist())
        pose, _ = self._newton((float(target[0]), float(target[1]), float(target[2])),
                               start, tol, max_iter)
        x = np.array(pose)
        if check:
            x = self.check_pose(x)
        self._last_pose = pose
        return x

    def forward_values(self, lengths: Vec, tol: float = 1.0e-13, max_iter: int = 30
                       ) -> tuple[Vec, list[Vec]]:
        """Forward kinematics on plain floats from the previous solution, no stroke check.

        The control laws' hot path: same iteration as :meth:`pose_from_rod_lengths` with
        ``check=False``, returning the pose and the rod Jacobian rows there.

        Raises:
            WorkspaceError: near a singularity, divergence or no convergence.
        """
        pose, rows = self._newton(lengths, self._last_pose, tol, max_iter)
        self._last_pose = pose
        return pose, rows

    def _newton(self, lengths: Vec, start: Vec, tol: float, max_iter: int
                ) -> tuple[Vec, list[Vec]]:
        try:
            return self.kernel.forward_kinematics(lengths, start, tol, max_iter)
        except ArithmeticError as err:
            raise WorkspaceError(f'rod lengths {list(lengths)}: {err}') from err
