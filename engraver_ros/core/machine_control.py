"""The three control laws (the paper's eqs. 10-12) in the 5-DOF machine's joint space.

Joints q = (x_g, y_g, L1, L2, L3) [m] in JointState order (gantry_x, gantry_y, rod_1..3),
efforts tau = (F_x, F_y, F_1, F_2, F_3) [N] (:mod:`engraver_ros.core.gantry_dynamics`).
Each law is the head's law (:mod:`engraver_ros.core.control`) with five joints:

- ``pd``: tau = Kp e + Kd e', e = q_d - q. Kp [N/m], Kd [N s/m].
- ``pd_gravity``: tau = Kp e + Kd e' + G^(q) (G^ zero on the gantry axes, which move
  horizontally). Kp [N/m], Kd [N s/m].
- ``computed_torque``: tau = M^(q) u + c^(q, q') + G^(q) + F^(q'), u = q''_d + Kd e' + Kp e,
  with the full 5x5 model of the law's own :class:`GantryDynamics` (its gantry friction F^
  included). Kp [1/s^2], Kd [1/s]: with an exact model e'' + Kd e' + Kp e = 0 per joint.

Gains are 5 values (one per joint) or 1 (broadcast). The output is saturated per joint at
``force_limits_n`` (the machine's: gantry_x_force_max_n, gantry_y_force_max_n, and
rod_force_max_n on every rod, :func:`machine_force_limits`); a NaN effort is refused with
ValueError (a NaN passes a clip), as the head's ``saturate`` does.

Default gains (:data:`MACHINE_DEFAULT_GAINS`): the rods take the head's defaults (the
paper's Kp = 2000 N/m, Kd = 6000 N s/m for pd and pd_gravity; for computed torque
:data:`CT_ROD_GAINS`, the gain sweep's choice). The gantry axes (project choice; the paper
has no gantry): computed torque 2000 1/s^2 and 2 sqrt(2000) 1/s, critically damped (the
model makes the unit mass); pd and pd_gravity Kp = 2e5 N/m,
Kd = 1.4e4 N s/m ~ 2 sqrt(Kp m) with m ~ 230-240 kg the axes' moving mass with the 110 kg
head and reflected drive inertia (critically damped, about 29 rad/s; a 30 N Coulomb friction
leaves 0.15 mm of static error, 1 m/s^2 of gantry acceleration about 1.2 mm of lag).

Clamped gantry (``head_only``, :meth:`MachineLaw.command_clamped`): with the gantry held at
home by an ideal clamp (x_g'' = 0) the rods' rows of every law reduce to the head's law in
rod space (the rod block of the 5x5 M is the head's rod-space inertia; c, G likewise), so
the rods are commanded by the head's own :class:`~engraver_ros.core.control.ControlLaw`
(same gains, the model's head :class:`~engraver_ros.core.dynamics.Dynamics`): the same
floats as the head-only controller, bit for bit; the clamped gantry gets 0.
"""

from __future__ import annotations

import abc
import math
from typing import Any, ClassVar

import numpy as np

from .control import LAW_NAMES, ControlLaw, MotionReference, MotionState, make_law
from .gantry_dynamics import GantryDynamics
from .params import MachineParams
from .validate import FloatArray, finite_array

__all__ = [
    'CT_GANTRY_GAINS',
    'CT_ROD_GAINS',
    'GANTRY_PD_GAINS',
    'MACHINE_DEFAULT_GAINS',
    'MACHINE_LAW_NAMES',
    'JointReference',
    'JointState',
    'MachineComputedTorque',
    'MachineLaw',
    'MachinePD',
    'MachinePDGravity',
    'machine_force_limits',
    'make_machine_law',
    'saturate_joints',
]

Vec5 = tuple[float, float, float, float, float]

#: Names accepted by :func:`make_machine_law` (the head's law names).
MACHINE_LAW_NAMES = LAW_NAMES

#: pd / pd_gravity gains of the gantry axes (Kp [N/m], Kd [N s/m]), project choice.
GANTRY_PD_GAINS: tuple[float, float] = (2.0e5, 1.4e4)

#: computed_torque's rod gains (Kp [1/s^2], Kd [1/s]): the gain sweep's choice
#: (docs/results.md, section 3c).
CT_ROD_GAINS: tuple[float, float] = (8000.0, 89.4)
#: computed_torque's gantry gains (Kp [1/s^2], Kd [1/s]), project choice: critically damped
#: at 44.7 rad/s (not part of the gain sweep).
CT_GANTRY_GAINS: tuple[float, float] = (2000.0, 2.0 * math.sqrt(2000.0))

#: Gains used when none are given: (kp, kd) per law, 5 values each, in that law's units.
MACHINE_DEFAULT_GAINS: dict[str, tuple[Vec5, Vec5]] = {
    'pd': ((GANTRY_PD_GAINS[0],) * 2 + (2000.0,) * 3,
           (GANTRY_PD_GAINS[1],) * 2 + (6000.0,) * 3),
    'pd_gravity': ((GANTRY_PD_GAINS[0],) * 2 + (2000.0,) * 3,
                   (GANTRY_PD_GAINS[1],) * 2 + (6000.0,) * 3),
    'computed_torque': ((CT_GANTRY_GAINS[0],) * 2 + (CT_ROD_GAINS[0],) * 3,
                        (CT_GANTRY_GAINS[1],) * 2 + (CT_ROD_GAINS[1],) * 3),
}


def _tuple5(arr: FloatArray) -> Vec5:
    v = arr.tolist()
    return (v[0], v[1], v[2], v[3], v[4])


def _gains5(value: Any, name: str) -> FloatArray:
    try:
        raw = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f'{name} must be a number or 5 numbers, got {value!r}') from err
    arr = finite_array(np.full(5, float(raw)) if raw.ndim == 0 else raw, name, (5,))
    if np.any(arr < 0.0):
        raise ValueError(f'{name} must be >= 0, got {arr.tolist()}')
    return arr


def machine_force_limits(params: MachineParams) -> FloatArray:
    """Per-joint effort limits [N]: gantry_x/y_force_max_n, then rod_force_max_n x 3."""
    r = params.rod_force_max_n
    return np.array([params.gantry_x_force_max_n, params.gantry_y_force_max_n, r, r, r])


def saturate_joints(efforts: Any, limits: Any) -> Vec5:
    """Clip each joint effort to [-limit, limit] [N]; ``limits`` None leaves them as they are.

    Raises:
        ValueError: an effort is NaN (a NaN compares false both ways and would pass a clip).
    """
    f = tuple(float(v) for v in efforts)
    if len(f) != 5:
        raise ValueError(f'joint efforts must be 5 values, got {list(f)}')
    if any(v != v for v in f):
        raise ValueError(f'joint efforts must not be NaN, got {list(f)}')
    if limits is None:
        return (f[0], f[1], f[2], f[3], f[4])
    lim = tuple(float(v) for v in limits)
    out = [min(max(v, -lv), lv) for v, lv in zip(f, lim, strict=True)]
    return (out[0], out[1], out[2], out[3], out[4])


class JointReference(MotionReference):
    """Desired joint motion q_d, q_d', q_d'' (5 each) [m, m/s, m/s^2]."""

    SIZE: ClassVar[int] = 5


class JointState(MotionState):
    """Measured joint motion q, q' (5 each) [m, m/s]."""

    SIZE: ClassVar[int] = 5


class MachineLaw(abc.ABC):
    """A joint-space law of the 5-DOF machine: efforts [N] from a reference and a state.

    Args:
        kp, kd: gains, a scalar or 5 values (law's units, see the module doc).
        model: the law's own model (required by pd_gravity and computed_torque); it may
            have other params than the plant (model error).
        force_limits_n: per-joint effort limits [N] (5 values or a scalar), None: none.

    Raises:
        ValueError: a gain is negative or not finite, a limit not positive, or a
            model-based law has no model.
    """

    name: ClassVar[str]
    kp_unit: ClassVar[str]
    kd_unit: ClassVar[str]
    needs_model: ClassVar[bool] = False

    def __init__(self, kp: Any, kd: Any, model: GantryDynamics | None = None,
                 force_limits_n: Any = None) -> None:
        self.kp = _gains5(kp, 'kp')
        self.kd = _gains5(kd, 'kd')
        if self.needs_model and model is None:
            raise ValueError(f'model is required by law {self.name!r}')
        self.model = model
        if force_limits_n is None:
            self.force_limits_n: FloatArray | None = None
        else:
            lim = _gains5(force_limits_n, 'force_limits_n')
            if np.any(lim <= 0.0):
                raise ValueError(f'force_limits_n must be > 0, got {lim.tolist()}')
            self.force_limits_n = lim
        self._limits: Vec5 | None = None if self.force_limits_n is None \
            else _tuple5(self.force_limits_n)
        self._kp: Vec5 = _tuple5(self.kp)
        self._kd: Vec5 = _tuple5(self.kd)
        self.unsaturated: FloatArray = np.zeros(5)
        """Efforts before saturation at the last command [N]."""
        self.acceleration_command: FloatArray = np.zeros(5)
        """computed_torque: u = q''_d + Kd e' + Kp e at the last command [m/s^2]."""
        # The rods' law when the gantry is clamped (see the module doc); no limit here,
        # the per-joint saturation below does the same min/max.
        self.head_law: ControlLaw = make_law(
            self.name, self.kp[2:], self.kd[2:],
            model=None if model is None else model.head, force_limit_n=None)

    def command(self, reference: JointReference, state: JointState) -> FloatArray:
        """Efforts (F_x, F_y, F_1, F_2, F_3) [N], saturated per joint."""
        r, s = reference, state
        return np.array(self.command_values(
            _tuple5(r.positions), _tuple5(r.velocities), _tuple5(r.accelerations),
            _tuple5(s.positions), _tuple5(s.velocities)))

    def command_values(self, ref_q: Vec5, ref_qd: Vec5, ref_qdd: Vec5, q: Vec5, qd: Vec5
                       ) -> Vec5:
        """:meth:`command` on plain floats (5-tuples in, 5-tuple out)."""
        tau = self._law(ref_q, ref_qd, ref_qdd, q, qd)
        self.unsaturated = np.array(tau)
        return saturate_joints(tau, self._limits)

    def command_clamped(self, ref_q: Vec5, ref_qd: Vec5, ref_qdd: Vec5, q: Vec5, qd: Vec5
                        ) -> Vec5:
        """Efforts with the gantry clamped at home (``head_only``).

        The rods: the head's law (:attr:`head_law`) on the rod parts, bit for bit the
        head-only controller's forces, saturated as :meth:`command_values` does. The
        gantry: 0 exactly: the clamp holds it and its drives are off (a head_only plant
        refuses any other gantry effort).
        """
        rods = self.head_law.command_values(ref_q[2:], ref_qd[2:], ref_qdd[2:], q[2:], qd[2:])
        tau = (0.0, 0.0, rods[0], rods[1], rods[2])
        self.unsaturated = np.array(tau)
        return saturate_joints(tau, self._limits)

    def _pd(self, qd_: Vec5, qd_dot: Vec5, q: Vec5, q_dot: Vec5) -> Vec5:
        kp, kd = self._kp, self._kd
        out = [kp[i] * (qd_[i] - q[i]) + kd[i] * (qd_dot[i] - q_dot[i]) for i in range(5)]
        return (out[0], out[1], out[2], out[3], out[4])

    @abc.abstractmethod
    def _law(self, qd_: Vec5, qd_dot: Vec5, qd_ddot: Vec5, q: Vec5, q_dot: Vec5) -> Vec5:
        """Unsaturated efforts [N]."""

    def describe(self) -> str:
        """One line naming the law and its gains with units."""
        return (f'machine {self.name}: kp = {self.kp.tolist()} {self.kp_unit}, '
                f'kd = {self.kd.tolist()} {self.kd_unit}')


class MachinePD(MachineLaw):
    """tau = Kp e + Kd e' per joint. Kp [N/m], Kd [N s/m]."""

    name = 'pd'
    kp_unit = 'N/m'
    kd_unit = 'N s/m'

    def _law(self, qd_: Vec5, qd_dot: Vec5, qd_ddot: Vec5, q: Vec5, q_dot: Vec5) -> Vec5:
        return self._pd(qd_, qd_dot, q, q_dot)


class MachinePDGravity(MachinePD):
    """tau = Kp e + Kd e' + G^(q), G^ the model's (zero on the gantry axes)."""

    name = 'pd_gravity'
    needs_model = True

    def _law(self, qd_: Vec5, qd_dot: Vec5, qd_ddot: Vec5, q: Vec5, q_dot: Vec5) -> Vec5:
        assert self.model is not None
        g = self.model.gravity(np.array(q))
        pd = self._pd(qd_, qd_dot, q, q_dot)
        out = [pd[i] + float(g[i]) for i in range(5)]
        return (out[0], out[1], out[2], out[3], out[4])


class MachineComputedTorque(MachineLaw):
    """tau = M^ u + c^ + G^ + F^, u = q''_d + Kd e' + Kp e. Kp [1/s^2], Kd [1/s]."""

    name = 'computed_torque'
    kp_unit = '1/s^2'
    kd_unit = '1/s'
    needs_model = True

    def _law(self, qd_: Vec5, qd_dot: Vec5, qd_ddot: Vec5, q: Vec5, q_dot: Vec5) -> Vec5:
        assert self.model is not None
        kp, kd = self._kp, self._kd
        u = [qd_ddot[i] + kd[i] * (qd_dot[i] - q_dot[i]) + kp[i] * (qd_[i] - q[i])
             for i in range(5)]
        self.acceleration_command = np.array(u)
        tau = self.model.inverse_dynamics(np.array(q), np.array(q_dot), self.acceleration_command,
                                          friction=True)
        return _tuple5(tau)


_LAWS: dict[str, type[MachineLaw]] = {
    cls.name: cls for cls in (MachinePD, MachinePDGravity, MachineComputedTorque)}


def make_machine_law(name: str, params: MachineParams, kp: Any = None, kd: Any = None,
                     model: GantryDynamics | None = None, force_limits_n: Any = 'machine'
                     ) -> MachineLaw:
    """Build the machine law ``name`` (one of :data:`MACHINE_LAW_NAMES`).

    Args:
        name: the law.
        params: the machine (its limits; and the model's params when ``model`` is None).
        kp, kd: gains (None: :data:`MACHINE_DEFAULT_GAINS`).
        model: the law's model (None: ``GantryDynamics(params)``, an exact model).
        force_limits_n: ``'machine'`` (:func:`machine_force_limits`), None, or 5 values.

    Raises:
        ValueError: unknown name, or bad gains, model or limits.
    """
    try:
        cls = _LAWS[name]
    except (KeyError, TypeError) as err:
        raise ValueError(f'law must be one of {", ".join(MACHINE_LAW_NAMES)}, '
                         f'got {name!r}') from err
    dkp, dkd = MACHINE_DEFAULT_GAINS[name]
    limits = machine_force_limits(params) if isinstance(force_limits_n, str) \
        and force_limits_n == 'machine' else force_limits_n
    return cls(dkp if kp is None else kp, dkd if kd is None else kd,
               model=GantryDynamics(params) if model is None else model,
               force_limits_n=limits)
