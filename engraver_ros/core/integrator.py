"""Fixed-step RK4 plant of the working head: rod forces held over each control period."""

from __future__ import annotations

from dataclasses import dataclass
from math import isfinite
from typing import Any

import numpy as np

from .kernel import HeadKernel, Vec, saturate
from .params import MachineParams
from .validate import FloatArray, positive, vec3

__all__ = ['Plant', 'PlantDivergedError', 'PlantStep', 'check_proposed']


class PlantDivergedError(RuntimeError):
    """The integrated state left the range where the model holds (NaN, inf, or tilt)."""


def check_proposed(from_step: int, steps: int) -> None:
    """Refuse a step to commit that was proposed at another step count than ``steps``.

    Raises:
        ValueError: ``from_step`` is not ``steps``.
    """
    if from_step != steps:
        raise ValueError(f'step proposed at step {from_step}, the plant is at {steps}')


#: Tilt beyond which the pose parametrization (Hooke joint) is no longer meaningful [rad].
_TILT_GUARD = 1.4


class Plant:
    """The head's rigid-body dynamics integrated with classic RK4 in pose coordinates.

    State: pose x = (alpha, beta, zp) [rad, rad, m] and its rate. Inputs, held constant
    over one period ``dt_s`` (zero-order hold, as a sampled controller applies them):
    rod forces [N], saturated at ``rod_force_max_n``, and a tool-tip force [N] in base_link.
    Beyond the stroke, one-sided spring-damper end stops act on the rods.
    """

    def __init__(self, params: MachineParams, dt_s: float, substeps: int = 1,
                 pose: Any = None, pose_rate: Any = None, end_stops: bool = True,
                 saturate: bool = True) -> None:
        """Create the plant at ``pose`` (home when None) and ``pose_rate`` (rest when None).

        Raises:
            ValueError: bad period, substep count or initial state.
        """
        self.params = params
        self.kernel = HeadKernel(params)
        self.dt_s = positive(dt_s, 'dt_s')
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f'substeps must be an integer >= 1, got {substeps!r}')
        self.substeps = substeps
        self.end_stops = bool(end_stops)
        self.saturate = bool(saturate)
        self._t0 = 0.0
        self.time_s = 0.0
        self.steps = 0
        self.applied_forces: Vec = (0.0, 0.0, 0.0)
        """Rod forces applied over the last step, after saturation [N]."""
        self.saturated_steps = 0
        """Steps in which at least one commanded force was clipped."""
        self._x: Vec = (0.0, 0.0, params.home_zp_m)
        self._v: Vec = (0.0, 0.0, 0.0)
        self.reset(pose, pose_rate)

    def reset(self, pose: Any = None, pose_rate: Any = None, time_s: float = 0.0) -> None:
        """Put the plant at a pose [rad, rad, m] and rate, at ``time_s`` [s]."""
        x = (0.0, 0.0, self.params.home_zp_m) if pose is None else vec3(pose, 'pose')
        v = (0.0, 0.0, 0.0) if pose_rate is None else vec3(pose_rate, 'pose_rate')
        self._x = (float(x[0]), float(x[1]), float(x[2]))
        self._v = (float(v[0]), float(v[1]), float(v[2]))
        self._t0 = float(time_s)
        self.time_s = self._t0
        self.steps = 0
        self.saturated_steps = 0

    # -- state ------------------------------------------------------------------------------

    @property
    def pose(self) -> FloatArray:
        """Pose (alpha, beta, zp) [rad, rad, m]."""
        return np.array(self._x)

    @property
    def pose_rate(self) -> FloatArray:
        """Pose rate [rad/s, rad/s, m/s]."""
        return np.array(self._v)

    def rod_state(self) -> tuple[FloatArray, FloatArray]:
        """Rod lengths [m] and rates [m/s]."""
        lengths, rates = self.rod_state_values()
        return np.array(lengths), np.array(rates)

    def rod_state_values(self) -> tuple[list[float], list[float]]:
        """:meth:`rod_state` as plain floats: rod lengths [m] and rates [m/s]."""
        lengths, _, rates, _ = self.kernel.rod_motion(*self._x, *self._v)
        return lengths, rates

    def tip_position(self) -> Vec:
        """Tool tip position in base_link [m] (plain floats)."""
        return self.kernel.tip(*self._x)

    def tip_state(self) -> tuple[FloatArray, FloatArray]:
        """Tool tip position [m] and velocity [m/s] in base_link."""
        pos, cols, _ = self.kernel.tip_motion(*self._x, 0.0, 0.0, 0.0)
        vel = np.array(cols).T @ np.array(self._v)
        return np.array(pos), vel

    def energy(self) -> float:
        """Kinetic plus gravitational potential energy [J] (end stops not included)."""
        mm = self.kernel.terms(*self._x, 0.0, 0.0, 0.0)[0]
        m11, m12, m13, m22, m23, m33 = mm
        v1, v2, v3 = self._v
        kinetic = 0.5 * (m11 * v1 * v1 + m22 * v2 * v2 + m33 * v3 * v3) \
            + m12 * v1 * v2 + m13 * v1 * v3 + m23 * v2 * v3
        return kinetic + self.kernel.potential_energy(*self._x)

    # -- stepping ---------------------------------------------------------------------------

    def step(self, rod_forces: Any, tip_force: Any = (0.0, 0.0, 0.0)) -> None:
        """Advance one period ``dt_s`` with the inputs held.

        Args:
            rod_forces: commanded axial forces F1..F3, positive extending the rod [N].
            tip_force: external force on the tool tip, base_link [N].

        Raises:
            ValueError: an input is not a finite 3-vector.
            PlantDivergedError: the state became non-finite or tilted beyond the model.
        """
        self.commit(self.propose(rod_forces, tip_force))

    def propose(self, rod_forces: Any, tip_force: Any = (0.0, 0.0, 0.0)) -> PlantStep:
        """Integrate one period from the current state without taking the step.

        :meth:`commit` then takes it; ``step`` is ``commit(propose(...))``. A realtime
        plant integrates as soon as the command for the current state arrives and commits
        at the next tick, so that the integration is not between the tick and the state.

        Raises:
            ValueError: an input is not a finite 3-vector.
            PlantDivergedError: the state became non-finite or tilted beyond the model.
        """
        try:
            f1, f2, f3 = (float(v) for v in rod_forces)
            e1, e2, e3 = (float(v) for v in tip_force)
            ok = all(isfinite(v) for v in (f1, f2, f3, e1, e2, e3))
        except (TypeError, ValueError):
            ok = False
        if not ok:  # name the bad argument
            vec3(rod_forces, 'rod_forces')
            vec3(tip_force, 'tip_force')
        ext = (e1, e2, e3)
        commanded = (f1, f2, f3)
        forces = saturate(commanded, self.kernel.fmax if self.saturate else None)
        saturated = forces != commanded
        h = self.dt_s / self.substeps
        accel = self.kernel.accel
        stops = self.end_stops
        x, v = self._x, self._v
        for _ in range(self.substeps):
            x, v = _rk4(accel, x, v, forces, ext, stops, h)
        if not all(isfinite(c) for c in (*x, *v)) or abs(x[0]) > _TILT_GUARD \
                or abs(x[1]) > _TILT_GUARD:
            raise PlantDivergedError(
                f'plant state diverged at t = {self.time_s + self.dt_s:.6g} s: pose {x}, '
                f'rate {v} (unstable gains for this period, or forces beyond the model)')
        return PlantStep(self.steps, forces, saturated, x, v)

    def hold(self) -> None:
        """Advance one period with the rods braked: lengths locked, at rest, no actuator force.

        A mechanical brake on every rod: the pose is kept, its rate set to zero, and the
        actuators apply nothing (the brake carries the load); sim time advances. The next
        :meth:`step` starts from rest at the held pose (a clean hand-over).
        """
        self.applied_forces = (0.0, 0.0, 0.0)
        self._v = (0.0, 0.0, 0.0)
        self.steps += 1
        self.time_s = self._t0 + self.steps * self.dt_s

    def commit(self, step: PlantStep) -> None:
        """Take a step made by :meth:`propose` from the current state.

        Raises:
            ValueError: the step was proposed from another state (another step count).
        """
        check_proposed(step.from_step, self.steps)
        self.applied_forces = step.forces
        self.saturated_steps += 1 if step.saturated else 0
        self._x, self._v = step.pose, step.pose_rate
        self.steps += 1
        self.time_s = self._t0 + self.steps * self.dt_s


@dataclass(frozen=True)
class PlantStep:
    """One integrated period, not yet taken: see :meth:`Plant.propose`."""

    from_step: int
    forces: Vec
    """The applied rod forces after saturation [N]."""
    saturated: bool
    pose: Vec
    """Pose at the period's end [rad, rad, m]."""
    pose_rate: Vec
    """Pose rate at the period's end [rad/s, rad/s, m/s]."""


def _rk4(accel: Any, x: Vec, v: Vec, forces: Vec, ext: Vec, stops: bool, h: float
         ) -> tuple[Vec, Vec]:
    """One classic Runge-Kutta step of x'' = accel(x, x')."""
    hh = 0.5 * h
    a1 = accel(x, v, forces, ext, stops)
    x2 = (x[0] + hh * v[0], x[1] + hh * v[1], x[2] + hh * v[2])
    v2 = (v[0] + hh * a1[0], v[1] + hh * a1[1], v[2] + hh * a1[2])
    a2 = accel(x2, v2, forces, ext, stops)
    x3 = (x[0] + hh * v2[0], x[1] + hh * v2[1], x[2] + hh * v2[2])
    v3 = (v[0] + hh * a2[0], v[1] + hh * a2[1], v[2] + hh * a2[2])
    a3 = accel(x3, v3, forces, ext, stops)
    x4 = (x[0] + h * v3[0], x[1] + h * v3[1], x[2] + h * v3[2])
    v4 = (v[0] + h * a3[0], v[1] + h * a3[1], v[2] + h * a3[2])
    a4 = accel(x4, v4, forces, ext, stops)
    s = h / 6.0
    xn = (x[0] + s * (v[0] + 2.0 * v2[0] + 2.0 * v3[0] + v4[0]),
          x[1] + s * (v[1] + 2.0 * v2[1] + 2.0 * v3[1] + v4[1]),
          x[2] + s * (v[2] + 2.0 * v2[2] + 2.0 * v3[2] + v4[2]))
    vn = (v[0] + s * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0]),
          v[1] + s * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1]),
          v[2] + s * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2]))
    return xn, vn
