"""Kinematics of the working head: tip <-> pose <-> rod lengths, Jacobians, workspace."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .kernel import HeadKernel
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
        self._last_pose = self.home_pose()

    def home_pose(self) -> FloatArray:
        """The home pose (0, 0, home_zp) [rad, rad, m]."""
        return np.array([0.0, 0.0, self.params.home_zp_m])

    # -- workspace --------------------------------------------------------------------------

    def workspace_violation(self, pose: Any) -> str | None:
        """Describe the first workspace limit ``pose`` violates, or None when inside."""
        a, b, z = vec3(pose, 'pose').tolist()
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
        t = vec3(tip, 'tip')
        dist = float(np.linalg.norm(t))
        zp = dist - self.params.tool_length_m
        if zp <= 0.0:
            raise WorkspaceError(f'tip {t.tolist()} is within the tool length '
                                 f'{self.params.tool_length_m} m of A1: unreachable')
        u = -t / dist
        pose = np.array([math.atan2(-u[1], u[2]), math.asin(max(-1.0, min(1.0, u[0]))), zp])
        if u[2] <= 0.0:
            raise WorkspaceError(f'tip {t.tolist()} is not below the static platform')
        return self.check_pose(pose) if check else pose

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
        pose = self.tip_to_pose(tip, check=check)
        vel = vec3(tip_velocity, 'tip_velocity')
        acc = vec3(tip_acceleration, 'tip_acceleration')
        jac = self.tip_jacobian(pose)
        rate = np.linalg.solve(jac, vel)
        _, _, bias = self.kernel.tip_motion(*pose.tolist(), *rate.tolist())
        return pose, rate, np.linalg.solve(jac, acc - np.array(bias))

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
        x = vec3(pose, 'pose')
        v = vec3(pose_rate, 'pose_rate')
        acc = vec3(pose_acceleration, 'pose_acceleration')
        lengths, rows, rates, bias = self.kernel.rod_motion(*x.tolist(), *v.tolist())
        return np.array(lengths), np.array(rates), np.array(rows) @ acc + np.array(bias)

    def rod_motion_from_tip(self, tip: Any, tip_velocity: Any, tip_acceleration: Any,
                            check: bool = True) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Rod lengths, rates and accelerations that move the tip as given (the reference)."""
        pose, rate, acc = self.pose_motion_from_tip(tip, tip_velocity, tip_acceleration, check)
        return self.rod_motion(pose, rate, acc)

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
        start = self._last_pose if seed is None else vec3(seed, 'seed')
        try:
            pose, _ = self.kernel.forward_kinematics(
                (float(target[0]), float(target[1]), float(target[2])),
                (float(start[0]), float(start[1]), float(start[2])), tol, max_iter)
        except ArithmeticError as err:
            raise WorkspaceError(f'rod lengths {target.tolist()}: {err}') from err
        x = np.array(pose)
        if check:
            x = self.check_pose(x)
        self._last_pose = x
        return x
