"""Tool-tip trajectories with analytic velocity and acceleration (base_link, SI units)."""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .validate import FloatArray, finite_float, positive, typed_spec, vec3

__all__ = [
    'Circle',
    'Hold',
    'Line',
    'SmoothStart',
    'TipSample',
    'Trajectory',
    'make_trajectory',
]


@dataclass(frozen=True)
class TipSample:
    """Tool-tip reference at one time: position [m], velocity [m/s], acceleration [m/s^2]."""

    time_s: float
    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray


class Trajectory(abc.ABC):
    """A tip path p(t) with p'(t), p''(t); times before 0 sample the start."""

    kind: str = ''

    def sample(self, t: float) -> TipSample:
        """Reference at time ``t`` [s] (sim time from the run's start).

        Raises:
            ValueError: ``t`` is not a finite number.
        """
        ts = finite_float(t, 't')
        p, v, a = self._eval(max(ts, 0.0))
        if ts < 0.0:
            v, a = np.zeros(3), np.zeros(3)
        return TipSample(ts, p, v, a)

    @abc.abstractmethod
    def _eval(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position, velocity, acceleration at t >= 0."""

    def start(self) -> FloatArray:
        """Position at t = 0 [m]."""
        return self._eval(0.0)[0]


class Hold(Trajectory):
    """Stay at one point [m]."""

    kind = 'hold'

    def __init__(self, point_m: Any) -> None:
        self.point_m = vec3(point_m, 'point_m')

    def _eval(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self.point_m.copy(), np.zeros(3), np.zeros(3)


class Circle(Trajectory):
    """The paper's circle: x = cx + r sin(2 pi t / T + phi), y = cy + r cos(...), z = cz.

    With phi = 0 it starts at (cx, cy + r, cz), as the paper's does, and runs clockwise
    seen from above (+Z).
    """

    kind = 'circle'

    def __init__(self, radius_m: float = 0.1, period_s: float = 7.0,
                 center_m: Any = (0.0, 0.0, -0.5), phase_rad: float = 0.0) -> None:
        self.radius_m = positive(radius_m, 'radius_m')
        self.period_s = positive(period_s, 'period_s')
        self.center_m = vec3(center_m, 'center_m')
        self.phase_rad = finite_float(phase_rad, 'phase_rad')

    def _eval(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        w = 2.0 * math.pi / self.period_s
        r = self.radius_m
        s, c = math.sin(w * t + self.phase_rad), math.cos(w * t + self.phase_rad)
        p = self.center_m + np.array([r * s, r * c, 0.0])
        v = np.array([r * w * c, -r * w * s, 0.0])
        a = np.array([-r * w * w * s, -r * w * w * c, 0.0])
        return p, v, a


class Line(Trajectory):
    """Straight line from ``start_m`` to ``end_m`` at a constant feed [m/s], then hold.

    With ``accel_m_s2`` > 0 the speed follows a trapezoid (triangle when the line is
    short); with 0 the feed starts and stops at once (the velocity steps).
    """

    kind = 'line'

    def __init__(self, start_m: Any, end_m: Any, feed_m_s: float = 0.02,
                 accel_m_s2: float = 0.0, start_time_s: float = 0.0) -> None:
        self.start_m = vec3(start_m, 'start_m')
        self.end_m = vec3(end_m, 'end_m')
        self.feed_m_s = positive(feed_m_s, 'feed_m_s')
        self.accel_m_s2 = positive(accel_m_s2, 'accel_m_s2', allow_zero=True)
        self.start_time_s = positive(start_time_s, 'start_time_s', allow_zero=True)
        delta = self.end_m - self.start_m
        self.length_m = float(np.linalg.norm(delta))
        if self.length_m == 0.0:
            raise ValueError('end_m must differ from start_m')
        self.direction = delta / self.length_m
        v, a, dist = self.feed_m_s, self.accel_m_s2, self.length_m
        if a == 0.0:
            self._v_peak, self._t_acc = v, 0.0
        elif v * v / a <= dist:
            self._v_peak, self._t_acc = v, v / a
        else:
            self._v_peak = math.sqrt(dist * a)
            self._t_acc = self._v_peak / a
        d_acc = 0.5 * self._v_peak * self._t_acc
        self._t_cruise = (dist - 2.0 * d_acc) / self._v_peak
        self.duration_s = 2.0 * self._t_acc + self._t_cruise
        """Time from the line's start to its end [s]."""

    def _path(self, t: float) -> tuple[float, float, float]:
        """Arc length [m], speed [m/s] and tangential acceleration [m/s^2] at t."""
        tau = t - self.start_time_s
        vp, ta, tc, a = self._v_peak, self._t_acc, self._t_cruise, self.accel_m_s2
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        if tau < ta:
            return 0.5 * a * tau * tau, a * tau, a
        if tau < ta + tc:
            return 0.5 * vp * ta + vp * (tau - ta), vp, 0.0
        if tau < 2.0 * ta + tc:
            rem = 2.0 * ta + tc - tau
            return self.length_m - 0.5 * a * rem * rem, a * rem, -a
        return self.length_m, 0.0, 0.0

    def _eval(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        s, sd, sdd = self._path(t)
        return self.start_m + s * self.direction, sd * self.direction, sdd * self.direction


class SmoothStart(Trajectory):
    """Blend from a start point into another trajectory over ``ramp_s`` seconds.

    p = (1 - b) p_start + b q(t), b(t) the quintic smoothstep 10 s^3 - 15 s^4 + 6 s^5
    (s = t / ramp_s), whose rate and acceleration vanish at both ends: a machine at rest
    at ``start_m`` starts with no jump in reference position, velocity or acceleration.
    """

    def __init__(self, inner: Trajectory, start_m: Any, ramp_s: float) -> None:
        self.inner = inner
        self.start_m = vec3(start_m, 'start_m')
        self.ramp_s = positive(ramp_s, 'ramp_s')
        self.kind = inner.kind

    def _eval(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        q, qd, qdd = self.inner._eval(t)
        if t >= self.ramp_s:
            return q, qd, qdd
        s = t / self.ramp_s
        b = s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
        bd = 30.0 * s * s * (1.0 - s) ** 2 / self.ramp_s
        bdd = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / self.ramp_s ** 2
        diff = q - self.start_m
        return (self.start_m + b * diff, bd * diff + b * qd, bdd * diff + 2.0 * bd * qd + b * qdd)


_KINDS: dict[str, tuple[type[Trajectory], tuple[str, ...]]] = {
    'circle': (Circle, ('radius_m', 'period_s', 'center_m', 'phase_rad')),
    'line': (Line, ('start_m', 'end_m', 'feed_m_s', 'accel_m_s2', 'start_time_s')),
    'hold': (Hold, ('point_m',)),
}


def make_trajectory(spec: Mapping[str, Any], start_m: Any = None) -> Trajectory:
    """Build a trajectory from a mapping such as a scenario file's ``trajectory`` section.

    Args:
        spec: ``type`` (circle, line or hold), that type's arguments by name, and an
            optional ``ramp_s`` (> 0 blends in from ``start_m`` over that time [s]).
        start_m: the machine's tip position at t = 0 [m], needed when ``ramp_s`` > 0.

    Raises:
        ValueError: unknown type or argument name, or a bad value (named).
    """
    cls, args, extras = typed_spec(spec, 'trajectory', _KINDS, extra=('ramp_s',))
    ramp = positive(extras.get('ramp_s', 0.0), 'trajectory.ramp_s', allow_zero=True)
    traj = cls(**args)
    if ramp > 0.0:
        if start_m is None:
            raise ValueError('trajectory.ramp_s > 0 needs the start position start_m')
        traj = SmoothStart(traj, start_m, ramp)
    return traj
