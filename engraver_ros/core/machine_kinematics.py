"""Kinematics of the 5-DOF machine: the gantry (X, Y) carrying the parallel head.

Frames (docs/conventions.md, "The 5-DOF machine"): ``world`` is Z up; ``base_link`` is
``world`` translated by (x_g, y_g, 0), so with the gantry at home the two coincide.
Joints q = (x_g, y_g, L1, L2, L3) [m], in the order of every JointState (gantry_x,
gantry_y, rod_1, rod_2, rod_3). The tool pose is the tip position in ``world`` [m] and
the tool axis' tilts A = alpha (about X) and B = beta (about Y) [rad].

Sign conventions (those of :mod:`engraver_ros.core.kinematics` and its kernel):

- the head's pose x = (alpha, beta, zp), R = Rx(alpha) Ry(beta);
- the tool axis n = R ez = (sin b, -sin a cos b, cos a cos b) points from the tip up to
  A1 (the base_link origin); n_z > 0 for every tilt below pi/2;
- the tip in base_link is T = -(zp + Ld + extra) n, with ``extra`` the G43 tool length
  added to the machine's Ld (``tool_length_m``) along the same axis;
- hence T_z = -(zp + Ld + extra) n_z, and for a given tilt and tip height
  zp = -T_z / n_z - (Ld + extra); the tip's lateral offset in base_link is
  (T_x, T_y) = -(zp + Ld + extra) (n_x, n_y), and the gantry takes
  (x_g, y_g) = (X - T_x, Y - T_y).

Modes:

- ``head_only`` (the paper): the gantry is held at home (0, 0); the tip alone fixes the
  head's pose, so the tilts are outputs (a requested tilt must equal the head's).
- ``tcp``: the head takes Z and the tilts, the gantry the rest of X and Y.

Velocities: the tool velocity (tip velocity (3,) in world, tilt rates (2,)) is J(q) qd
with the 5x5 Jacobian of :meth:`MachineKinematics.jacobian`; the inverse maps
(:meth:`MachineKinematics.joint_motion_of_tool`) give the joint positions, rates and
accelerations of a tool motion with analytic velocity and acceleration, as the head's
``rod_motion_from_tip`` does.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from .kernel import Vec, solve3
from .kinematics import BOUNDARY_TOLERANCE, Kinematics, WorkspaceError
from .params import KINEMATICS_MODES, MachineParams
from .validate import FloatArray, finite_array, finite_float, vec3

__all__ = ['MODES', 'MachineKinematics', 'Mode', 'axis_of_quaternion', 'cut_axis',
           'tilts_of_quaternion', 'tool_quaternion']

Mode = Literal['head_only', 'tcp']
#: The modes a :class:`MachineKinematics` runs in.
MODES: tuple[str, ...] = KINEMATICS_MODES
#: Largest difference between a requested tilt (or tilt rate, acceleration) and the
#: head's in ``head_only`` mode [rad, rad/s, rad/s^2].
TILT_TOLERANCE = 1.0e-9

ToolPose = tuple[FloatArray, float, float]
JointMotion = tuple[FloatArray, FloatArray, FloatArray]


def tool_quaternion(alpha: float, beta: float) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of R = Rx(alpha) Ry(beta) [rad] (qx(alpha) qy(beta)).

    The orientation of the tool frame in tip/reference and tip/state: its z axis is the
    tool axis R ez, pointing from the tip up the tool.
    """
    ca, sa = math.cos(0.5 * alpha), math.sin(0.5 * alpha)
    cb, sb = math.cos(0.5 * beta), math.sin(0.5 * beta)
    return (sa * cb, ca * sb, sa * sb, ca * cb)


def axis_of_quaternion(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """The tool axis R ez of the quaternion (x, y, z, w) (unit to round-off)."""
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def cut_axis(alpha: float, beta: float) -> tuple[float, float, float]:
    """The tool axis the cut takes for tilts (alpha, beta) [rad]: that of the quaternion
    tip/state carries, so that a cut rebuilt from a bag is the plant's bit for bit."""
    return axis_of_quaternion(*tool_quaternion(alpha, beta))


#: Largest departure of a quaternion's norm from 1 that :func:`tilts_of_quaternion` takes.
QUATERNION_TOLERANCE = 1.0e-6


def tilts_of_quaternion(x: float, y: float, z: float, w: float) -> tuple[float, float]:
    """Tilts (alpha, beta) [rad] of the tool axis n = R ez of a unit quaternion (x, y, z, w).

    beta = asin(n_x), alpha = atan2(-n_y, n_z), as the head's tip -> pose map; a spin
    about the tool axis does not matter (the tool is axisymmetric) and is not asked for.
    The inverse of :func:`tool_quaternion` to round-off.

    Raises:
        ValueError: a value is not finite, the norm is off 1 by more than
            :data:`QUATERNION_TOLERANCE`, or the axis points down (n_z <= 0).
    """
    if not all(math.isfinite(v) for v in (x, y, z, w)):
        raise ValueError(f'quaternion {[x, y, z, w]} is not finite')
    norm2 = x * x + y * y + z * z + w * w
    if abs(norm2 - 1.0) > 2.0 * QUATERNION_TOLERANCE:
        raise ValueError(f'quaternion {[x, y, z, w]} is not a unit quaternion (norm^2 '
                         f'{norm2:.9g})')
    nx = 2.0 * (x * z + w * y)
    ny = 2.0 * (y * z - w * x)
    nz = 1.0 - 2.0 * (x * x + y * y)
    if nz <= 0.0:
        raise ValueError(f'quaternion {[x, y, z, w]} turns the tool axis to '
                         f'{[nx, ny, nz]}, not upward (n_z > 0)')
    return math.atan2(-ny, nz), math.asin(max(-1.0, min(1.0, nx)))


def _vec2(value: Any, name: str) -> tuple[float, float]:
    arr = finite_array(value, name, (2,))
    return float(arr[0]), float(arr[1])


class MachineKinematics:
    """Forward and inverse kinematics of the gantry + head machine.

    Args:
        params: the machine description (head geometry, limits, gantry travel, Ld).
        mode: ``'head_only'`` (gantry at home, the paper) or ``'tcp'``.

    Raises:
        ValueError: ``mode`` is not one of :data:`MODES`.
    """

    def __init__(self, params: MachineParams, mode: str = 'head_only') -> None:
        if mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
        self.params = params
        self.mode: str = mode
        self.head = Kinematics(params)

    # -- limits -----------------------------------------------------------------------------

    def gantry_violation(self, x_g: float, y_g: float) -> str | None:
        """Describe the gantry travel limit (x_g, y_g) [m] violates, or None when inside."""
        p, eps = self.params, BOUNDARY_TOLERANCE
        if not p.gantry_x_min_m - eps <= x_g <= p.gantry_x_max_m + eps:
            return (f'gantry_x = {x_g:.6g} m outside travel '
                    f'[gantry_x_min_m, gantry_x_max_m] = '
                    f'[{p.gantry_x_min_m}, {p.gantry_x_max_m}] m')
        if not p.gantry_y_min_m - eps <= y_g <= p.gantry_y_max_m + eps:
            return (f'gantry_y = {y_g:.6g} m outside travel '
                    f'[gantry_y_min_m, gantry_y_max_m] = '
                    f'[{p.gantry_y_min_m}, {p.gantry_y_max_m}] m')
        return None

    def _check_head_pose(self, a: float, b: float, z: float) -> None:
        why = self.head.workspace_violation((a, b, z))
        if why is not None:
            raise WorkspaceError(f'{self.mode}: head pose outside the workspace: {why}')

    def _check_gantry(self, x_g: float, y_g: float) -> None:
        why = self.gantry_violation(x_g, y_g)
        if why is not None:
            raise WorkspaceError(f'{self.mode}: {why}')

    def _ld(self, tool_length_extra_m: float) -> float:
        extra = finite_float(tool_length_extra_m, 'tool_length_extra_m')
        return self.params.tool_length_m + extra

    # -- forward ----------------------------------------------------------------------------

    def head_pose(self, q: Any, seed: Any = None, check: bool = True) -> FloatArray:
        """The head's pose (alpha, beta, zp) for joints ``q`` (rod lengths -> pose).

        Args:
            q: joints (x_g, y_g, L1, L2, L3) [m].
            seed: Newton start pose; None starts from the previous solution.
            check: raise WorkspaceError outside the stroke, head workspace or gantry travel.
        """
        qa = finite_array(q, 'q', (5,))
        if check:
            self._check_gantry(float(qa[0]), float(qa[1]))
        try:
            return self.head.pose_from_rod_lengths(qa[2:], seed=seed, check=check)
        except WorkspaceError as err:
            raise WorkspaceError(f'{self.mode}: {err}') from err

    def tool_pose(self, q: Any, tool_length_extra_m: float = 0.0, seed: Any = None,
                  check: bool = True) -> ToolPose:
        """Forward kinematics: tip position in world [m] and tilts alpha, beta [rad].

        The head's pose comes from the rod lengths (Newton, :meth:`Kinematics.
        pose_from_rod_lengths`); the tip is -(zp + Ld + extra) R ez in base_link, plus
        (x_g, y_g, 0). The tool axis is R ez (see :meth:`tool_axis`). The gantry is taken
        as given in both modes (in ``head_only`` it should be at home).

        Args:
            q: joints (x_g, y_g, L1, L2, L3) [m].
            tool_length_extra_m: G43 tool length added to Ld [m].
            seed: Newton start pose; None starts from the previous solution.
            check: raise WorkspaceError outside the stroke, head workspace or gantry travel.
        """
        ld = self._ld(tool_length_extra_m)
        qa = finite_array(q, 'q', (5,))
        a, b, z = self.head_pose(qa, seed=seed, check=check).tolist()
        r = z + ld
        sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
        tip = np.array([float(qa[0]) - r * sb, float(qa[1]) + r * sa * cb, -r * ca * cb])
        return tip, a, b

    @staticmethod
    def tool_axis(alpha: float, beta: float) -> FloatArray:
        """The tool axis R ez, R = Rx(alpha) Ry(beta): unit, from the tip towards A1."""
        sa, ca = math.sin(alpha), math.cos(alpha)
        sb, cb = math.sin(beta), math.cos(beta)
        return np.array([sb, -sa * cb, ca * cb])

    # -- inverse ----------------------------------------------------------------------------

    def _tcp_pose(self, tip: Vec, a: float, b: float, ld: float, check: bool
                  ) -> tuple[Vec, float, float]:
        """Head pose and gantry (x_g, y_g) for a tip in world and tilts, ``tcp`` mode."""
        if not (abs(a) < 0.5 * math.pi and abs(b) < 0.5 * math.pi):
            raise WorkspaceError(f'tcp: tilts alpha = {a:.6g}, beta = {b:.6g} rad do not '
                                 'point the tool down (|tilt| < pi/2 required)')
        sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
        nz = ca * cb
        r = -tip[2] / nz          # zp + Ld + extra, from T_z = -r n_z
        z = r - ld
        x_g = tip[0] + r * sb     # X - T_x with T_x = -r n_x
        y_g = tip[1] - r * sa * cb  # Y - T_y with T_y = -r n_y = r sa cb
        if check:
            self._check_head_pose(a, b, z)
            self._check_gantry(x_g, y_g)
        return (a, b, z), x_g, y_g

    def _head_only_pose(self, tip: Vec, extra: float, check: bool) -> Vec:
        """Head pose for a tip in world with the gantry at home, ``head_only`` mode."""
        try:
            a, b, z = self.head.tip_to_pose(tip, check=False).tolist()
            if extra != 0.0:
                z -= extra  # |T| - (Ld + extra)
                if z <= 0.0:
                    raise WorkspaceError(f'tip {list(tip)} is within the tool length '
                                         f'{self.params.tool_length_m + extra} m of A1: '
                                         'unreachable')
        except WorkspaceError as err:
            raise WorkspaceError(f'head_only: {err}') from err
        if check:
            self._check_gantry(0.0, 0.0)
            self._check_head_pose(a, b, z)
        return (a, b, z)

    def _check_tilt_match(self, what: str, given: tuple[float | None, float | None],
                          head: tuple[float, float]) -> None:
        for name, g, h in zip(('alpha', 'beta'), given, head, strict=True):
            if g is not None and abs(g - h) > TILT_TOLERANCE:
                raise WorkspaceError(
                    f'head_only mode: the tip fixes the head\'s {name} {what} to {h:.9g}; '
                    f'{g:.9g} was asked (use tcp mode to tilt the tool freely)')

    def head_pose_of_tool(self, tip_world: Any, alpha: float | None = None,
                          beta: float | None = None, tool_length_extra_m: float = 0.0,
                          check: bool = True) -> tuple[FloatArray, float, float]:
        """Head pose (alpha, beta, zp) and gantry (x_g, y_g) for a tool pose (see
        :meth:`joints_of_tool`)."""
        ld = self._ld(tool_length_extra_m)
        tip = tuple(vec3(tip_world, 'tip_world').tolist())
        ga = None if alpha is None else finite_float(alpha, 'alpha')
        gb = None if beta is None else finite_float(beta, 'beta')
        if self.mode == 'head_only':
            pose = self._head_only_pose(tip, ld - self.params.tool_length_m, check)
            self._check_tilt_match('', (ga, gb), (pose[0], pose[1]))
            return np.array(pose), 0.0, 0.0
        pose, x_g, y_g = self._tcp_pose(tip, 0.0 if ga is None else ga,
                                        0.0 if gb is None else gb, ld, check)
        return np.array(pose), x_g, y_g

    def joints_of_tool(self, tip_world: Any, alpha: float | None = None,
                       beta: float | None = None, tool_length_extra_m: float = 0.0,
                       check: bool = True) -> FloatArray:
        """Inverse kinematics (closed form): joints q for a tool pose.

        Args:
            tip_world: tip position in world [m].
            alpha, beta: tool tilts A, B [rad]. ``tcp``: None means 0 (vertical tool).
                ``head_only``: None, or equal to the head's tilt the tip fixes.
            tool_length_extra_m: G43 tool length added to Ld along the tool axis [m].
            check: raise WorkspaceError outside the head's workspace (tilt, zp, rod
                stroke) or the gantry's travel.

        Returns:
            q = (x_g, y_g, L1, L2, L3) [m].

        Raises:
            ValueError: an argument is not finite or has the wrong shape.
            WorkspaceError: a limit is violated (the message names the mode and the limit),
                or in ``head_only`` a requested tilt differs from the head's.
        """
        pose, x_g, y_g = self.head_pose_of_tool(tip_world, alpha, beta, tool_length_extra_m,
                                                check)
        lengths = self.head.rod_lengths(pose)
        return np.array([x_g, y_g, lengths[0], lengths[1], lengths[2]])

    # -- velocities -------------------------------------------------------------------------

    def _head_terms(self, pose: Vec, rate: Vec, ld: float
                    ) -> tuple[list[Vec], Vec, list[Vec], list[float]]:
        """Tip Jacobian rows and bias, rod Jacobian rows and bias at (pose, rate)."""
        trows, tbias = self._tip_terms(pose, rate, ld)
        _, lrows, _, lbias = self.head.kernel.rod_motion(*pose, *rate)
        return trows, tbias, lrows, lbias

    def _tip_terms(self, pose: Vec, rate: Vec, ld: float) -> tuple[list[Vec], Vec]:
        """Tip Jacobian rows and bias at (pose, rate) (no rod terms: no dynamics kernel)."""
        a, b, z = pose
        extra = ld - self.params.tool_length_m
        # The kernel's tip uses r = z + Ld: z + extra gives r = zp + Ld + extra.
        _, cols, tbias = self.head.kernel.tip_motion(a, b, z + extra, rate[0], rate[1], rate[2])
        c0, c1, c2 = cols
        return [(c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2])], tbias

    def jacobian(self, q: Any, tool_length_extra_m: float = 0.0, seed: Any = None,
                 check: bool = True) -> FloatArray:
        """J(q) (5x5): (tip velocity in world (3,), tilt rates (2,)) = J(q) qd.

        J = [[E, J_T J_L^-1], [0, S J_L^-1]] with E = the gantry's unit columns (x, y),
        J_T the head's tip Jacobian, J_L its rod Jacobian and S the (alpha, beta) rows.
        The same in both modes (in ``head_only`` the gantry's rates are zero).

        Raises:
            WorkspaceError: the rod Jacobian is singular, or (with ``check``) a limit.
        """
        ld = self._ld(tool_length_extra_m)
        pose = tuple(self.head_pose(q, seed=seed, check=check).tolist())
        trows, _, lrows, _ = self._head_terms(pose, (0.0, 0.0, 0.0), ld)
        jl = np.array(lrows)
        if abs(np.linalg.det(jl)) <= 1.0e-12 * np.prod(np.linalg.norm(jl, axis=1)):
            raise WorkspaceError(f'{self.mode}: rod Jacobian singular at pose {list(pose)}')
        jli = np.linalg.inv(jl)
        out = np.zeros((5, 5))
        out[0, 0] = out[1, 1] = 1.0
        out[:3, 2:] = np.array(trows) @ jli
        out[3:, 2:] = jli[:2]
        return out

    def tool_velocity(self, q: Any, qd: Any, tool_length_extra_m: float = 0.0,
                      seed: Any = None, check: bool = True) -> FloatArray:
        """Tool velocity (tip velocity [m/s] (3,), alpha rate, beta rate [rad/s]) = J qd."""
        qda = finite_array(qd, 'qd', (5,))
        return self.jacobian(q, tool_length_extra_m, seed, check) @ qda

    def tool_acceleration(self, q: Any, qd: Any, qdd: Any, tool_length_extra_m: float = 0.0,
                          seed: Any = None, check: bool = True) -> FloatArray:
        """Tool acceleration (tip [m/s^2] (3,), tilts [rad/s^2] (2,)) = J qdd + Jdot qd."""
        ld = self._ld(tool_length_extra_m)
        qda = finite_array(qd, 'qd', (5,))
        qdda = finite_array(qdd, 'qdd', (5,))
        pose = tuple(self.head_pose(q, seed=seed, check=check).tolist())
        _, _, lrows, _ = self._head_terms(pose, (0.0, 0.0, 0.0), ld)
        rate = solve3(lrows, float(qda[2]), float(qda[3]), float(qda[4]))
        if rate is None:
            raise WorkspaceError(f'{self.mode}: rod Jacobian singular at pose {list(pose)}')
        trows, tbias, _, lbias = self._head_terms(pose, rate, ld)
        pacc = solve3(lrows, float(qdda[2]) - lbias[0], float(qdda[3]) - lbias[1],
                      float(qdda[4]) - lbias[2])
        assert pacc is not None  # same matrix as for the rate
        tip = [sum(trows[k][j] * pacc[j] for j in range(3)) + tbias[k] for k in range(3)]
        return np.array([tip[0] + qdda[0], tip[1] + qdda[1], tip[2], pacc[0], pacc[1]])

    def joint_motion_of_tool(self, tip_world: Any, tip_velocity: Any, tip_acceleration: Any,
                             alpha: float | None = None, beta: float | None = None,
                             tilt_rates: Any = None, tilt_accelerations: Any = None,
                             tool_length_extra_m: float = 0.0, check: bool = True
                             ) -> JointMotion:
        """Joint positions, rates and accelerations for an analytic tool motion.

        ``head_only``: the gantry stays at home (zero rates); the head follows the tip as
        :meth:`Kinematics.rod_motion_from_tip` (bit for bit with no extra tool length);
        requested tilts, tilt rates and accelerations must be None or match the head's.
        ``tcp``: the head's pose rate (alpha', beta') is the tilt rates (None: 0), zp' from
        the tip's vertical velocity; the gantry takes the rest of the tip's X, Y motion;
        likewise for the accelerations (with the Jdot xdot bias terms).

        Args:
            tip_world: tip position in world [m]; tip_velocity [m/s]; tip_acceleration
                [m/s^2].
            alpha, beta: tilts [rad] (see :meth:`joints_of_tool`).
            tilt_rates: (alpha', beta') [rad/s]; tilt_accelerations: [rad/s^2].
            tool_length_extra_m: G43 tool length added to Ld [m].
            check: raise WorkspaceError outside the head's workspace or gantry travel.

        Returns:
            (q, qd, qdd), each (x_g, y_g, L1, L2, L3) in m, m/s, m/s^2.

        Raises:
            WorkspaceError: a limit, a singular Jacobian, or a tilt mismatch in head_only.
        """
        ld = self._ld(tool_length_extra_m)
        extra = ld - self.params.tool_length_m
        tip: Vec = tuple(vec3(tip_world, 'tip_world').tolist())
        vel: Vec = tuple(vec3(tip_velocity, 'tip_velocity').tolist())
        acc: Vec = tuple(vec3(tip_acceleration, 'tip_acceleration').tolist())
        ga = None if alpha is None else finite_float(alpha, 'alpha')
        gb = None if beta is None else finite_float(beta, 'beta')
        rates = None if tilt_rates is None else _vec2(tilt_rates, 'tilt_rates')
        taccs = None if tilt_accelerations is None else _vec2(tilt_accelerations,
                                                                'tilt_accelerations')
        if self.mode == 'head_only':
            return self._head_only_motion(tip, vel, acc, (ga, gb), rates, taccs, extra, check)
        a = 0.0 if ga is None else ga
        b = 0.0 if gb is None else gb
        da, db = (0.0, 0.0) if rates is None else rates
        dda, ddb = (0.0, 0.0) if taccs is None else taccs
        pose, x_g, y_g = self._tcp_pose(tip, a, b, ld, check)
        trows, _ = self._tip_terms(pose, (0.0, 0.0, 0.0), ld)
        # Tip z: vz = J_T[2] . (da, db, dz); J_T[2][2] = -n_z < 0 for |tilts| < pi/2.
        t2 = trows[2]
        dz = (vel[2] - t2[0] * da - t2[1] * db) / t2[2]
        rate = (da, db, dz)
        trows, tbias = self._tip_terms(pose, rate, ld)
        ddz = (acc[2] - tbias[2] - t2[0] * dda - t2[1] * ddb) / t2[2]
        pacc = (dda, ddb, ddz)
        head_v = [sum(trows[k][j] * rate[j] for j in range(3)) for k in range(2)]
        head_a = [sum(trows[k][j] * pacc[j] for j in range(3)) + tbias[k] for k in range(2)]
        lengths, lrates, laccs = self.head._rod_motion(pose, rate, pacc)
        q = np.array([x_g, y_g, *lengths])
        qd = np.array([vel[0] - head_v[0], vel[1] - head_v[1], *lrates])
        qdd = np.array([acc[0] - head_a[0], acc[1] - head_a[1], *laccs])
        return q, qd, qdd

    def _head_only_motion(self, tip: Vec, vel: Vec, acc: Vec,
                          tilts: tuple[float | None, float | None],
                          rates: tuple[float, float] | None,
                          taccs: tuple[float, float] | None, extra: float, check: bool
                          ) -> JointMotion:
        pose = self._head_only_pose(tip, extra, check)
        self._check_tilt_match('', tilts, (pose[0], pose[1]))
        trows, _ = self._tip_terms(pose, (0.0, 0.0, 0.0), self.params.tool_length_m + extra)
        rate = solve3(trows, vel[0], vel[1], vel[2])
        if rate is None:
            raise WorkspaceError(f'head_only: tip Jacobian singular at pose {list(pose)}')
        _, tbias = self._tip_terms(pose, rate, self.params.tool_length_m + extra)
        pacc = solve3(trows, acc[0] - tbias[0], acc[1] - tbias[1], acc[2] - tbias[2])
        assert pacc is not None  # same matrix as for the rate
        if rates is not None:
            self._check_tilt_match('rate', rates, (rate[0], rate[1]))
        if taccs is not None:
            self._check_tilt_match('acceleration', taccs, (pacc[0], pacc[1]))
        lengths, lrates, laccs = self.head._rod_motion(pose, rate, pacc)
        return (np.array([0.0, 0.0, *lengths]), np.array([0.0, 0.0, *lrates]),
                np.array([0.0, 0.0, *laccs]))
