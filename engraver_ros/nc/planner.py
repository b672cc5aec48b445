"""Look-ahead planner: canonical moves -> a blended, jerk-limited tip motion within the limits.

The whole program is planned before it runs (so the look-ahead spans every segment, far
more than LinuxCNC's 50), in four steps:

1. geometry: every move becomes a primitive (a line or a helical arc); under G64 a
   corner becomes a circular blend within the path tolerance P, other corners keep
   their point (passed at a corner speed), under G61.1 every block ends at rest;
2. limits: per primitive, the largest speed, acceleration and jerk of the path
   parameter within the path limits and every rod's limits (through the IK, with the
   margin ROD_MARGIN; vectorised), and the workspace check (the first block whose path
   leaves it is named, file:line);
3. junction speeds: backward and forward passes with the S-curve's reach (a primitive
   starts and ends at rest in acceleration, so the reach over a primitive is a closed
   form); a primitive shorter than CRUISE_LENGTH_M is crossed at one speed;
4. profiles: per primitive, the time-optimal jerk-limited motion between its junction
   speeds, in closed form (:class:`~engraver_ros.nc.profile.SCurve`, solved for all
   primitives at once).

Steps 1 and 2, with the junctions' stops, rests and corner speeds, are
:mod:`engraver_ros.nc.segments` (:func:`~engraver_ros.nc.segments.build_segments`; its
module docstring tells how the blends, the bounds and the corner speed are found; the
blends are :mod:`engraver_ros.nc.blend`, the bounds :mod:`engraver_ros.nc.bounds`); steps
3 and 4 are :mod:`engraver_ros.nc.schedule`; this module holds the sampling and the
re-timing (:class:`PlannedPath`, :func:`plan_program`).

The motion can be re-timed while it runs (feed override, feed hold and resume) from any
sample time on: the new motion starts from the state (position, speed, acceleration) the
old one has there (ruckig, from that state to the segment's end, or the closed form from
rest in acceleration), so the change is smooth and every limit still holds; the
junction speeds and profiles after it are planned again (O(remaining segments): about
0.1 s for the 10,000-line long_program() from its start). A hold stops as soon as the
limits allow (within the segment when it can, otherwise at the least speed at each
junction on), then rests on the path until the resume.

A limitation of step 3: every junction is at rest in acceleration, so a chain of short
collinear segments changes speed slowly (by about J (d / 2v)^2 per segment of length d
at speed v): 0.5 mm segments need about a hundred of them to reach F6000 from rest.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from ..core.machine_simulate import ToolSample
from ..core.params import MachineParams
from ..core.trajectory import TipSample
from ..core.validate import FloatArray, finite_float
from .moves import Program
from .profile import (
    Limits,
    PlanError,
    Profile,
    RuckigMotion,
    SCurve,
    change_distance,
    least_speed,
    reachable_speed,
    stop_profile,
    transit_profile,
)
from .schedule import CRUISE_LENGTH_M, REACH_SHARE, Schedule, no_gc
from .segments import where
from .vectors import Vec3

__all__ = ['FEED_SCALE_RANGE', 'PlannedPath', 'plan_program']

#: Feed override range [-]: 10 % to 200 %.
FEED_SCALE_RANGE = (0.1, 2.0)
class PlannedPath(Schedule):
    """The planned tip motion of a program: samples with analytic velocity and acceleration.

    ``sample(t)`` follows the base class (times before 0 sample the start); after the end
    the tip rests at the program's last point. :meth:`tool_sample` adds the tool's tilts
    (``mode`` tcp; head_only leaves them to the head). :meth:`set_feed_scale`,
    :meth:`hold` and :meth:`resume` re-time the motion from a time on (the trajectory
    generator calls them at its next unpublished step).
    """

    kind = 'program'

    # -- sampling ------------------------------------------------------------------------

    def _piece_at(self, t: float) -> int:
        t0s = self._t0s
        i = self._last
        if i + 1 < len(t0s) and t0s[i] <= t < t0s[i + 1]:
            return i
        if i + 2 < len(t0s) and t0s[i + 1] <= t < t0s[i + 2]:
            self._last = i + 1
            return i + 1
        i = bisect.bisect_right(t0s, t) - 1
        if i < 0:
            i = 0
        self._last = i
        return i

    def path_state(self, t: float) -> tuple[int, float, float, float]:
        """Segment index, position along it [m], speed [m/s], acceleration [m/s^2] at t."""
        if not self.segments:
            return -1, 0.0, 0.0, 0.0
        if t >= self.duration_s:
            return len(self.segments) - 1, self.segments[-1].length, 0.0, 0.0
        piece = self._pieces[self._piece_at(t)]
        s, v, a = piece.at(t)
        return piece.primitive, s, v, a

    def sample(self, t: float) -> TipSample:
        ts = t if type(t) is float and math.isfinite(t) else finite_float(t, 't')
        p, v, a = self._eval_tuple(ts if ts > 0.0 else 0.0)
        if ts < 0.0:
            return TipSample(ts, np.array(p), np.zeros(3), np.zeros(3))
        return TipSample(ts, np.array(p), np.array(v), np.array(a))

    def _eval_tuple(self, t: float) -> tuple[Vec3, Vec3, Vec3]:
        k, s, v, a = self.path_state(t)
        if k < 0:
            return self._start, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        p, d1, d2 = self.segments[k].prim.at(s)
        vv = v * v
        return (p, (d1[0] * v, d1[1] * v, d1[2] * v),
                (d1[0] * a + d2[0] * vv, d1[1] * a + d2[1] * vv, d1[2] * a + d2[2] * vv))

    def tool_sample(self, t: float) -> ToolSample:
        """The tool reference at time ``t`` [s]: the tip as :meth:`sample` (the same
        arrays' values) and, in tcp, the tilts (alpha, beta) [rad] with their rates and
        accelerations, analytic: linear in the path parameter s within a move, so
        tilt' = dtilt/ds s_dot and tilt'' = dtilt/ds s_ddot. head_only: the tilts None
        (the head's tilts follow the tip)."""
        ref = self.sample(t)
        if self.mode != 'tcp':
            return ToolSample(ref.position, ref.velocity, ref.acceleration)
        ts = ref.time_s
        k, s, v, a = self.path_state(ts if ts > 0.0 else 0.0)
        if k < 0:
            tilt, d = self._start_tilt, (0.0, 0.0)
        else:
            seg = self.segments[k]
            tilt, d = seg.tilt_at(s), seg.dtilt
        if ts < 0.0:
            v = a = 0.0
        return ToolSample(ref.position, ref.velocity, ref.acceleration, tilt[0], tilt[1],
                          np.array([d[0] * v, d[1] * v]), np.array([d[0] * a, d[1] * a]))

    def _eval(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        p, v, a = self._eval_tuple(t)
        return np.array(p), np.array(v), np.array(a)

    def _piece_or_none(self, t: float) -> Profile | None:
        if not self._pieces or t >= self.duration_s or t < 0.0:
            return None
        return self._pieces[self._piece_at(t)]

    def resting(self, t: float) -> bool:
        """Whether the tip rests at time t in a piece without motion (a dwell or a hold)."""
        p = self._piece_or_none(t)
        return p is not None and p.kind in ('dwell', 'hold') and t >= p.t0

    def dwelling(self, t: float) -> bool:
        """Whether time t lies in a dwell (G4) of the program."""
        p = self._piece_or_none(t)
        return p is not None and p.kind == 'dwell' and p.t0 <= t

    def line_at(self, t: float) -> int:
        """The program line being executed at time t (0 before any motion)."""
        k, _, _, _ = self.path_state(t)
        if k < 0:
            return 0
        move = self.program.moves[self.segments[k].move]
        return move.source.line

    # -- re-timing -----------------------------------------------------------------------

    def set_feed_scale(self, t: float, scale: float) -> None:
        """Feed override from time ``t`` [s] on: feeds times ``scale`` (0.1 to 2.0).

        Rapids are not scaled; the limits cap every speed as before.

        Raises:
            ValueError: ``scale`` outside FEED_SCALE_RANGE.
        """
        lo, hi = FEED_SCALE_RANGE
        if not (isinstance(scale, (int, float)) and lo <= scale <= hi):
            raise ValueError(f'feed scale must be in [{lo}, {hi}], got {scale!r}')
        self.feed_scale = float(scale)
        if not self.held:
            self._retime(t)

    def hold(self, t: float) -> None:
        """Feed hold from time ``t`` on: the quickest stop within the limits, then rest."""
        if self.held:
            return
        self.held = True
        self._retime(t)

    def resume(self, t: float) -> None:
        """End a feed hold at time ``t`` (the motion restarts from rest)."""
        if not self.held:
            return
        self.held = False
        self._retime(t)

    def _retime(self, t: float) -> None:
        """Re-plan from time ``t`` on, from the state the motion has there."""
        if not self.segments or t >= self.duration_s:
            return
        with no_gc():
            self._retime_at(t)

    def _retime_at(self, t: float) -> None:
        t = max(t, 0.0)
        i = self._piece_at(t)
        p = self._pieces[i]
        if p.kind == 'hold':
            if not self.held:  # resume: the rest ends at t
                self._pieces[i] = p.truncated(t)
                self._replan(i + 1, t, p.primitive, p.s0, 0.0, 0.0)
            return
        if p.kind == 'dwell':
            # a dwell runs to its end; what follows is re-planned (or held) from there
            t_end = p.t0 + p.duration
            del self._pieces[i + 1:]
            if p.junction >= len(self.segments):
                self._finish(t_end)
            elif self.held:
                self._pieces.append(Profile(t_end, math.inf, p.primitive, p.s0, kind='hold'))
                self._finish(math.inf)
            else:
                self._replan(i + 1, t_end, p.primitive, p.s0, 0.0, 0.0)
            return
        s, v, a = p.at(t)
        # an end speed of this segment the state is known to reach: the old motion's
        # (0 when it stopped before the segment's end)
        end_s, end_v, _ = p.at(p.t0 + p.duration)
        self._seed = end_v if end_s >= self.segments[p.primitive].length - 1e-9 else 0.0
        if t > p.t0:
            self._pieces[i] = p.truncated(t)
            i += 1
        self._replan(i, t, p.primitive, s, v, a)

    def _replan(self, piece: int, t: float, k: int, s: float, v: float, a: float) -> None:
        """Replace the pieces from index ``piece`` by the motion from time ``t`` at
        position ``s`` of segment ``k``, speed ``v``, acceleration ``a``."""
        del self._pieces[piece:]
        if self.held:
            self._finish(self._stop(t, k, s, v, a))
            return
        target = self._junction_speeds(k + 1)[k + 1]
        t, v_end = self._current(t, k, s, v, a, target)
        if v_end != target:
            if v_end > 0.0 and self._stop_at[k + 1]:
                raise PlanError(f'{where(self._source(k))}: cannot re-time the motion here '
                                f'within the limits ({v_end:.6g} m/s at a stop)')
            self._junction_speeds(k + 1, v_end)
        self._finish(self._follow(t, k + 1))

    def _current(self, t: float, k: int, s: float, v: float, a: float, target: float
                 ) -> tuple[float, float]:
        """The motion from (s, v, a) to the end of segment k at ``target`` (or, when that
        cannot be reached, the nearest end speed that can); returns (end time, end speed)."""
        seg = self.segments[k]
        rest = seg.length - s
        if rest <= 0.0:
            return t, v
        cap = self._speed_cap(k)
        if a == 0.0 and (rest >= CRUISE_LENGTH_M or v == 0.0):
            # from rest in acceleration: the closed form, with the reachable end speeds
            lo = least_speed(v, rest, seg.acc, seg.jerk)
            hi = v + REACH_SHARE * (reachable_speed(v, rest, seg.acc, seg.jerk) - v)
            v_end = min(max(target, lo), hi)
            curve = SCurve(rest, v, v_end, max(cap, v_end), seg.acc, seg.jerk, s0=s)
            self._pieces.append(Profile(t, curve.duration, k, s, curve))
            return t + curve.duration, v_end
        limits = Limits(max(cap, v), seg.acc, seg.jerk)
        traj = transit_profile(limits, s, v, a, seg.length, target)
        v_end = target
        if traj is None:
            traj, v_end = self._nearest_end(k, s, v, a, target)
        self._pieces.append(Profile(t, traj.duration, k, s, traj))
        return t + traj.duration, v_end

    def _nearest_end(self, k: int, s: float, v: float, a: float, target: float
                     ) -> tuple[RuckigMotion, float]:
        """The reachable end speed of segment ``k`` from (s, v, a) nearest to ``target``
        (the speeds that can be reached form an interval), and its motion."""
        seg = self.segments[k]
        limits = Limits(max(self._speed_cap(k), v, seg.hard), seg.acc, seg.jerk)

        def trial(x: float) -> RuckigMotion | None:
            return transit_profile(limits, s, v, a, seg.length, x)

        # a reachable speed: the old motion's end speed, the speed now, a stop, else a
        # scan of the range
        found = []
        for x in (self._seed, v, 0.0):
            tr = trial(x)
            if tr is not None:
                found.append((x, tr))
                break
        if not found:
            grid = [limits.velocity * i / 64.0 for i in range(65)]
            found = [(x, tr) for x in grid if (tr := trial(x)) is not None]
        if not found:
            raise PlanError(f'{where(self._source(k))}: cannot re-time the motion here')
        x_ok, traj = min(found, key=lambda f: abs(f[0] - target))
        lo, hi = (x_ok, target) if target > x_ok else (target, x_ok)
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            got = trial(mid)
            if got is not None:
                x_ok, traj = mid, got
                if target > mid:
                    lo = mid
                else:
                    hi = mid
            elif target > x_ok:
                hi = mid
            else:
                lo = mid
            if hi - lo <= 1e-12 * max(hi, 1e-9):
                break
        return traj, x_ok

    def _stop(self, t: float, k: int, s: float, v: float, a: float) -> float:
        """Held: the quickest stop from (s, v, a) on segment k, then an open-ended rest;
        a stop that would run past the segment's end slows to the least speed at each
        junction on until one segment has room to stop. Returns the end time (inf)."""
        segs = self.segments
        n = len(segs)
        seg = segs[k]
        if v > 0.0 or a != 0.0:
            traj = stop_profile(Limits(max(self._speed_cap(k), v), seg.acc, seg.jerk), s, v, a)
            if traj.end <= seg.length:
                self._pieces.append(Profile(t, traj.duration, k, s, traj))
                t += traj.duration
                s = traj.end
                v = 0.0
            else:
                t, v = self._current(t, k, s, v, a, 0.0)
                s = seg.length
        while v > 0.0:
            if k + 1 >= n:  # pragma: no cover - the end junction is a stop
                break
            k += 1
            seg = segs[k]
            stop = change_distance(0.0, v, seg.acc, seg.jerk)
            if stop <= seg.length:
                curve = SCurve(stop, v, 0.0, v, seg.acc, seg.jerk)
                s = stop
                v_end = 0.0
            else:
                v_end = least_speed(v, seg.length, seg.acc, seg.jerk)
                curve = SCurve(seg.length, v, v_end, v, seg.acc, seg.jerk)
                s = seg.length
            self._pieces.append(Profile(t, curve.duration, k, 0.0, curve))
            t += curve.duration
            v = v_end
        self._pieces.append(Profile(t, math.inf, k, s, kind='hold'))
        return math.inf


def plan_program(program: Program, machine: MachineParams, period_s: float = 1e-3,
                 mode: str = 'head_only') -> PlannedPath:
    """Plan ``program`` for ``machine`` at the control period ``period_s`` [s].

    Args:
        program: the interpreted program.
        machine: its limits and geometry.
        period_s: the control period [s].
        mode: 'head_only' (the gantry at home, the rods' limits: the paper's machine) or
            'tcp' (the gantry takes X and Y, the head Z and the tilts A/B; the rods' and
            the gantry axes' rate and acceleration limits, the gantry's travel and the
            head's workspace).

    Raises:
        ValueError: an unknown mode.
        PlanError: a move leaves the workspace (named with its file and line; in tcp
            which: the gantry's travel or the head's workspace), cannot be made within the
            limits, or tilts the tool in head_only.
    """
    return PlannedPath(program, machine, period_s, mode)
