"""The paper's three control laws (eqs. 10-12) in rod space, behind one interface."""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any, ClassVar, Self

import numpy as np

from .dynamics import Dynamics
from .kernel import Vec, saturate
from .validate import FloatArray, finite_array, positive

__all__ = [
    'LAW_NAMES',
    'PD',
    'ComputedTorque',
    'ControlLaw',
    'MotionReference',
    'MotionState',
    'PDGravity',
    'RodReference',
    'RodState',
    'discrete_loop_radius',
    'gain_margin',
    'home_rod_mass',
    'late_gain_margins',
    'make_law',
]

#: Names accepted by :func:`make_law` (and by the controller's ``law`` parameter).
LAW_NAMES = ('pd', 'pd_gravity', 'computed_torque')


@dataclass(frozen=True)
class MotionReference:
    """Desired motion of SIZE joints: positions [m], rates [m/s], accelerations [m/s^2]."""

    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    SIZE: ClassVar[int] = 3

    @classmethod
    def of(cls, positions: Any, velocities: Any = None, accelerations: Any = None
           ) -> Self:
        """Build a validated reference; missing rates and accelerations are zero."""
        shape = (cls.SIZE,)
        zero = np.zeros(shape)
        return cls(finite_array(positions, 'reference.positions', shape),
                   zero if velocities is None
                   else finite_array(velocities, 'reference.velocities', shape),
                   zero if accelerations is None
                   else finite_array(accelerations, 'reference.accelerations', shape))


@dataclass(frozen=True)
class MotionState:
    """Measured motion of SIZE joints: positions [m] and rates [m/s]."""

    positions: FloatArray
    velocities: FloatArray
    SIZE: ClassVar[int] = 3

    @classmethod
    def of(cls, positions: Any, velocities: Any) -> Self:
        """Build a validated state."""
        shape = (cls.SIZE,)
        return cls(finite_array(positions, 'state.positions', shape),
                   finite_array(velocities, 'state.velocities', shape))


class RodReference(MotionReference):
    """Desired rod motion: lengths [m], rates [m/s], accelerations [m/s^2]."""


class RodState(MotionState):
    """Measured rod motion: lengths [m] and rates [m/s]."""


def _gains(value: Any, name: str) -> FloatArray:
    try:
        raw = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f'{name} must be a number or 3 numbers, got {value!r}') from err
    arr = finite_array(np.full(3, float(raw)) if raw.ndim == 0 else raw, name, (3,))
    if np.any(arr < 0.0):
        raise ValueError(f'{name} must be >= 0, got {arr.tolist()}')
    return arr


class ControlLaw(abc.ABC):
    """A rod-space control law: rod forces [N] from a reference and a measured state."""

    name: ClassVar[str]
    kp_unit: ClassVar[str]
    kd_unit: ClassVar[str]
    needs_model: ClassVar[bool] = False

    def __init__(self, kp: Any, kd: Any, model: Dynamics | None = None,
                 force_limit_n: float | None = None) -> None:
        """Set the gains (a scalar or one per rod) and, for model-based laws, the model.

        Raises:
            ValueError: a gain is negative or not finite, the force limit is not positive,
                or a model-based law has no model.
        """
        self.kp = _gains(kp, 'kp')
        self.kd = _gains(kd, 'kd')
        if self.needs_model and model is None:
            raise ValueError(f'model is required by law {self.name!r}')
        self.model = model
        self.force_limit_n = None if force_limit_n is None else positive(force_limit_n,
                                                                        'force_limit_n')
        self.unsaturated: FloatArray = np.zeros(3)
        """Rod forces before saturation at the last :meth:`command` [N]."""
        self._kp: Vec = tuple(self.kp.tolist())
        self._kd: Vec = tuple(self.kd.tolist())

    def command(self, reference: RodReference, state: RodState) -> FloatArray:
        """Rod forces [N] for this reference and state, saturated at the force limit."""
        r, s = reference, state
        return np.array(self.command_values(
            tuple(r.positions.tolist()), tuple(r.velocities.tolist()),
            tuple(r.accelerations.tolist()), tuple(s.positions.tolist()),
            tuple(s.velocities.tolist())))

    def command_values(self, ref_positions: Vec, ref_velocities: Vec, ref_accelerations: Vec,
                       positions: Vec, velocities: Vec) -> Vec:
        """:meth:`command` on plain floats (the controller node's hot path), bit for bit.

        Args:
            ref_positions, ref_velocities, ref_accelerations: the reference [m, m/s, m/s^2].
            positions, velocities: the measured rod state [m, m/s].

        Returns:
            Rod forces [N], saturated at the force limit.
        """
        tau = self._law(ref_positions, ref_velocities, ref_accelerations, positions,
                        velocities)
        self.unsaturated = np.array(tau)
        return saturate(tau, self.force_limit_n)

    @abc.abstractmethod
    def _law(self, qd: Vec, qd_dot: Vec, qd_ddot: Vec, q: Vec, q_dot: Vec) -> Vec:
        """Unsaturated rod forces [N] for the reference (qd, qd', qd'') and state (q, q')."""

    def describe(self) -> str:
        """One line naming the law and its gains with units."""
        return (f'{self.name}: kp = {self.kp.tolist()} {self.kp_unit}, '
                f'kd = {self.kd.tolist()} {self.kd_unit}')


class PD(ControlLaw):
    """Eq. 10: tau = Kp e + Kd e', e = q_d - q. Kp [N/m], Kd [N s/m]."""

    name = 'pd'
    kp_unit = 'N/m'
    kd_unit = 'N s/m'

    def _law(self, qd: Vec, qd_dot: Vec, qd_ddot: Vec, q: Vec, q_dot: Vec) -> Vec:
        kp, kd = self._kp, self._kd
        return (kp[0] * (qd[0] - q[0]) + kd[0] * (qd_dot[0] - q_dot[0]),
                kp[1] * (qd[1] - q[1]) + kd[1] * (qd_dot[1] - q_dot[1]),
                kp[2] * (qd[2] - q[2]) + kd[2] * (qd_dot[2] - q_dot[2]))


class PDGravity(PD):
    """Eq. 11: tau = Kp e + Kd e' + G^(q), G^ from the law's own model. Kp [N/m], Kd [N s/m]."""

    name = 'pd_gravity'
    needs_model = True

    def _law(self, qd: Vec, qd_dot: Vec, qd_ddot: Vec, q: Vec, q_dot: Vec) -> Vec:
        assert self.model is not None
        zero = (0.0, 0.0, 0.0)
        g = self.model.rod_inverse_values(q, zero, zero)
        pd = super()._law(qd, qd_dot, qd_ddot, q, q_dot)
        return (pd[0] + g[0], pd[1] + g[1], pd[2] + g[2])


class ComputedTorque(ControlLaw):
    """Eq. 12: tau = M^(q) u + V^(q, q') q' + G^(q), u = q''_d + Kd e' + Kp e.

    Kp [1/s^2], Kd [1/s]: with an exact model the error obeys e'' + Kd e' + Kp e = 0.
    """

    name = 'computed_torque'
    kp_unit = '1/s^2'
    kd_unit = '1/s'
    needs_model = True

    def _law(self, qd: Vec, qd_dot: Vec, qd_ddot: Vec, q: Vec, q_dot: Vec) -> Vec:
        assert self.model is not None
        kp, kd = self._kp, self._kd
        u = (qd_ddot[0] + kd[0] * (qd_dot[0] - q_dot[0]) + kp[0] * (qd[0] - q[0]),
             qd_ddot[1] + kd[1] * (qd_dot[1] - q_dot[1]) + kp[1] * (qd[1] - q[1]),
             qd_ddot[2] + kd[2] * (qd_dot[2] - q_dot[2]) + kp[2] * (qd[2] - q[2]))
        # M^ u + V^ q' + G^ is the model's inverse dynamics in rod space at (q, q', u)
        return self.model.rod_inverse_values(q, q_dot, u)


_LAWS: dict[str, type[ControlLaw]] = {cls.name: cls for cls in (PD, PDGravity, ComputedTorque)}


def make_law(name: str, kp: Any, kd: Any, model: Dynamics | None = None,
             force_limit_n: float | None = None) -> ControlLaw:
    """Build the law called ``name`` (one of :data:`LAW_NAMES`).

    Raises:
        ValueError: the name is unknown, or the gains, model or limit are invalid.
    """
    try:
        cls = _LAWS[name]
    except (KeyError, TypeError) as err:
        raise ValueError(f'law must be one of {", ".join(LAW_NAMES)}, got {name!r}') from err
    return cls(kp, kd, model=model, force_limit_n=force_limit_n)


def discrete_loop_radius(law: str, kp: Any, kd: Any, dt_s: float, mass: Any,
                         delay_steps: int = 0) -> float:
    """Spectral radius of the sampled error loop at rest (stable while below 1).

    The plant is linearized at rest in rod space, q'' = M^-1 tau (gravity stiffness and
    velocity terms vanish there or are negligible against the gains), the force is held
    over each period (zero-order hold; in lockstep with no extra delay), and the law feeds
    back e and e' sampled ``delay_steps`` periods before the period's start. A continuous
    design is only realized while this radius is well below 1.

    Args:
        law: one of :data:`LAW_NAMES` (pd and pd_gravity have the same loop).
        kp, kd: the law's gains (scalar or per rod) in the law's units.
        dt_s: the control period [s].
        mass: rod-space inertia M(q) at the operating point [kg], shape (3, 3).
        delay_steps: whole periods between the sample and the force it sets (0:
            lockstep; 1: each command one period late, as a realtime plant applies a
            late controller's) [-].

    Raises:
        ValueError: unknown law, bad gains, period, mass matrix or delay.
    """
    if law not in LAW_NAMES:
        raise ValueError(f'law must be one of {", ".join(LAW_NAMES)}, got {law!r}')
    dt = positive(dt_s, 'dt_s')
    m = finite_array(mass, 'mass', (3, 3))
    if isinstance(delay_steps, bool) or not isinstance(delay_steps, int) or delay_steps < 0:
        raise ValueError(f'delay_steps must be a whole number >= 0, got {delay_steps!r}')
    minv = np.linalg.inv(m)
    kp_m, kd_m = np.diag(_gains(kp, 'kp')), np.diag(_gains(kd, 'kd'))
    if law == 'computed_torque':
        kp_m, kd_m = m @ kp_m, m @ kd_m
    eye, zero = np.eye(3), np.zeros((3, 3))
    ad = np.block([[eye, dt * eye], [zero, eye]])
    bd = np.vstack([0.5 * dt * dt * minv, dt * minv])
    gain = np.hstack([kp_m, kd_m])
    if delay_steps == 0:
        closed = ad - bd @ gain
    else:  # the state (x_k, u_k-d .. u_k-1): the force applied now was set d periods ago
        d, n = delay_steps, 6 + 3 * delay_steps
        closed = np.zeros((n, n))
        closed[:6, :6], closed[:6, 6:9] = ad, bd
        for j in range(d - 1):  # the queue of forces moves on by one period
            closed[6 + 3 * j:9 + 3 * j, 9 + 3 * j:12 + 3 * j] = eye
        closed[n - 3:, :6] = -gain
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


def gain_margin(law: str, kp: Any, kd: Any, dt_s: float, mass: Any, delay_steps: int = 0,
                limit: float = 1e3) -> float:
    """The factor s >= 1 on both gains at which the sampled error loop at rest turns
    unstable (:func:`discrete_loop_radius` with ``delay_steps`` reaches 1), to a relative
    1e-9.

    For computed torque s is also the factor on the model's masses (the law's M^ u with
    M^ = s M acts as gains s Kp, s Kd), so with no delay and Kp dt / 2 < Kd the margin is
    2 / (Kd dt).

    Returns:
        s, 0.0 when the loop is unstable as set, ``limit`` when it is stable up to it.

    Raises:
        ValueError: as :func:`discrete_loop_radius`, or a limit not above 1.
    """
    kp_v, kd_v = _gains(kp, 'kp'), _gains(kd, 'kd')
    if not limit > 1.0:
        raise ValueError(f'limit must be > 1, got {limit!r}')

    def stable(s: float) -> bool:
        return discrete_loop_radius(law, s * kp_v, s * kd_v, dt_s, mass, delay_steps) < 1.0

    if not stable(1.0):
        return 0.0
    low, high = 1.0, 1.02
    while stable(high):  # the first unstable factor on a 2 % grid
        if high >= limit:
            return float(limit)
        low, high = high, min(high * 1.02, limit)
    while high - low > 1e-9 * low:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if stable(mid) else (low, mid)
    return low


def home_rod_mass(params: Any) -> FloatArray:
    """The rod-space mass matrix at the home pose, at rest [kg] (the sampled error loop's
    plant in :func:`discrete_loop_radius` and :func:`gain_margin`)."""
    from .kinematics import Kinematics

    kin, dyn = Kinematics(params), Dynamics(params)
    return dyn.rod_space(kin.rod_lengths(kin.home_pose()), np.zeros(3)).mass


def late_gain_margins(law: str, kp: Any, kd: Any, rate_hz: float, mass: Any
                      ) -> tuple[float, float]:
    """:func:`gain_margin` at ``rate_hz`` [Hz] as set and with every command one period
    late (what a realtime plant does with a command that comes after its tick)."""
    dt = 1.0 / positive(rate_hz, 'rate_hz')
    return (gain_margin(law, kp, kd, dt, mass),
            gain_margin(law, kp, kd, dt, mass, delay_steps=1))
