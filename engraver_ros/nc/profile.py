"""Jerk-limited 1-D motion along the path: S-curve reach bounds and ruckig profiles."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ruckig import ControlInterface, InputParameter, Result, Ruckig, RuckigError, Trajectory

__all__ = ['Limits', 'PlanError', 'Profile', 'change_distance', 'reachable_speed', 'stop_profile',
           'transit_profile']


class PlanError(ValueError):
    """The planner cannot make a motion (the message names the block and the reason)."""


@dataclass(frozen=True)
class Limits:
    """Bounds on the path parameter: speed [m/s], acceleration [m/s^2], jerk [m/s^3]."""

    velocity: float
    acceleration: float
    jerk: float


def change_distance(v0: float, v1: float, acc: float, jerk: float) -> float:
    """Distance [m] of the quickest S-curve from speed v0 to v1, at rest in acceleration
    at both ends (the profile is symmetric, so its mean speed is (v0 + v1) / 2)."""
    dv = abs(v1 - v0)
    if dv * jerk >= acc * acc:
        duration = dv / acc + acc / jerk
    else:
        duration = 2.0 * math.sqrt(dv / jerk)
    return 0.5 * (v0 + v1) * duration


def reachable_speed(v0: float, distance: float, acc: float, jerk: float) -> float:
    """Largest speed [m/s] an S-curve reaches from ``v0`` within ``distance`` [m] (the
    same bound holds backwards: the largest speed from which ``v0`` is reached)."""
    if distance <= 0.0:
        return v0
    # short change: J w^3 + 2 v0 w - d = 0 with w = sqrt(dv / J), one positive root
    p, q = 2.0 * v0 / jerk, distance / jerk
    disc = math.sqrt(q * q / 4.0 + p ** 3 / 27.0)
    w = math.cbrt(q / 2.0 + disc) + math.cbrt(q / 2.0 - disc)
    v1 = v0 + jerk * w * w
    if (v1 - v0) * jerk <= acc * acc:
        return v1
    # long change: v1^2 + (A^2/J) v1 + (v0 A^2/J - v0^2 - 2 A d) = 0
    b = acc * acc / jerk
    c = v0 * b - v0 * v0 - 2.0 * acc * distance
    return 0.5 * (-b + math.sqrt(b * b - 4.0 * c))


@dataclass(frozen=True)
class Profile:
    """A piece of the motion: ``trajectory`` from path position ``s0`` [m] at time ``t0`` [s].

    ``trajectory`` (ruckig, one degree of freedom) gives the position along the piece's
    primitive from its own start; None is a rest of ``duration`` at ``s0`` (a dwell, a hold).
    """

    t0: float
    duration: float
    primitive: int
    s0: float
    trajectory: Trajectory | None
    cruise: float = 0.0
    """Without a trajectory: the constant speed from ``s0`` [m/s] (0: a rest)."""

    def at(self, t: float) -> tuple[float, float, float]:
        """Position along the primitive [m], speed [m/s], acceleration [m/s^2] at time t."""
        if self.trajectory is None:
            if self.cruise:
                tau = min(max(t - self.t0, 0.0), self.duration)
                return self.s0 + self.cruise * tau, self.cruise, 0.0
            return self.s0, 0.0, 0.0
        tau = min(max(t - self.t0, 0.0), self.duration)
        p, v, a = self.trajectory.at_time(tau)
        return p[0], v[0], a[0]


_OTG = Ruckig(1)


def _input(limits: Limits, s: float, v: float, a: float) -> InputParameter:
    inp = InputParameter(1)
    inp.current_position = [s]
    inp.current_velocity = [v]
    inp.current_acceleration = [a]
    inp.max_velocity = [limits.velocity]
    inp.min_velocity = [0.0]
    inp.max_acceleration = [limits.acceleration]
    inp.max_jerk = [limits.jerk]
    return inp


def transit_profile(limits: Limits, s: float, v: float, a: float, s1: float, v1: float
                    ) -> Trajectory | None:
    """Time-optimal jerk-limited motion from (s, v, a) to (s1, v1, 0), never backwards.

    Returns:
        The trajectory, or None when no such motion exists (the end comes too soon).
    """
    inp = _input(limits, s, v, a)
    inp.target_position = [s1]
    inp.target_velocity = [v1]
    inp.target_acceleration = [0.0]
    traj = Trajectory(1)
    try:
        result = _OTG.calculate(inp, traj)
    except RuckigError:
        return None
    if result not in (Result.Working, Result.Finished):
        return None
    lo, hi = traj.position_extrema[0].min, traj.position_extrema[0].max
    if hi > s1 + 1e-9 or lo < s - 1e-9:
        return None
    return traj


def stop_profile(limits: Limits, s: float, v: float, a: float) -> Trajectory:
    """The quickest jerk-limited stop from (s, v, a): speed and acceleration 0 at its end."""
    inp = _input(limits, s, v, a)
    inp.control_interface = ControlInterface.Velocity
    inp.target_velocity = [0.0]
    inp.target_acceleration = [0.0]
    traj = Trajectory(1)
    _OTG.calculate(inp, traj)
    return traj
