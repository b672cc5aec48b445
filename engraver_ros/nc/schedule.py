"""Schedule: steps 3 and 4 of the planner on the segments of steps 1 and 2
(:mod:`.segments`): the junction speeds (backward and forward passes with the S-curve's
reach) and the pieces of motion in time order (S-curves, cruises, dwells)."""

from __future__ import annotations

import contextlib
import gc
import math
from collections.abc import Iterator, Mapping
from collections.abc import Set as AbstractSet

import numpy as np

from ..core.kinematics import Kinematics
from ..core.machine_kinematics import MODES
from ..core.params import MachineParams
from ..core.trajectory import Trajectory
from .moves import Program, Source, Vec2
from .profile import (
    PlanError,
    Profile,
    SCurve,
    change_distance,
    least_speed,
    reachable_speed,
    scurves,
)
from .segments import Segment, build_segments, where
from .vectors import Vec3

__all__ = ['CRUISE_LENGTH_M', 'REACH_SHARE', 'Schedule', 'no_gc']

#: Share of the S-curve's reach a junction speed may use (of the change of speed: round-
#: off room for the closed form).
REACH_SHARE = 1.0 - 1e-6
#: A segment shorter than this [m] is crossed at one speed (its two junction speeds are
#: made equal): the S-curve has no room to change speed there.
CRUISE_LENGTH_M = 1.0e-4


class Schedule(Trajectory):
    """A program's planned motion as pieces in time order, from its segments' junction
    speeds; :class:`~engraver_ros.nc.planner.PlannedPath` samples and re-times it."""

    def __init__(self, program: Program, machine: MachineParams, period_s: float = 1e-3,
                 mode: str = 'head_only') -> None:
        if mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
        self.program = program
        self.machine = machine
        self.mode = mode
        self.period_s = float(period_s)
        self.kin = Kinematics(machine)
        self.feed_scale = 1.0
        self.held = False
        self.segments: list[Segment] = []
        self._rests: Mapping[int, float] = {}  # junction index -> dwell [s] there
        self._stops: AbstractSet[int] = set()  # junctions with a stop (exact stop, G61.1)
        self._corner_caps: Mapping[int, float] = {}
        self._pieces: list[Profile] = []
        self._t0s: list[float] = []
        self._last = 0  # the piece sampled last (samples come in order)
        self._seed = 0.0  # re-timing: an end speed of the current segment known reachable
        start = program.start_m
        self._start: Vec3 = (float(start[0]), float(start[1]), float(start[2]))
        tilt = program.start_tilt_rad
        self._start_tilt: Vec2 = (float(tilt[0]), float(tilt[1]))
        self.duration_s = 0.0
        with no_gc():
            self._plan()

    def _plan(self) -> None:
        layout = build_segments(self.program, self.machine, self.period_s, self.kin,
                                self.mode)
        self.segments = layout.segments
        self._rests, self._stops, self._corner_caps = (layout.rests, layout.stops,
                                                       layout.corner_caps)
        self._arr_len, self._arr_acc, self._arr_jerk = layout.lengths, layout.acc, layout.jerk
        self._arr_hard, self._arr_feed = layout.hard, layout.feed
        n = len(self.segments)
        self._speeds = [0.0] * (n + 1)
        # per junction: the cap without the feeds, the lesser feed of both sides, a stop
        self._static_caps = [0.0] * (n + 1)
        self._feed_caps = [0.0] * (n + 1)
        self._stop_at = [True] * (n + 1)
        if n > 1:
            hard, feed = self._arr_hard, self._arr_feed
            self._static_caps[1:n] = np.minimum(hard[:-1], hard[1:]).tolist()
            self._feed_caps[1:n] = np.minimum(feed[:-1], feed[1:]).tolist()
            self._stop_at[1:n] = [False] * (n - 1)
            for j, cap in self._corner_caps.items():
                self._static_caps[j] = min(self._static_caps[j], cap)
            for j in self._stops:
                self._stop_at[j] = True
        if n:
            self._junction_speeds(0, 0.0)
            self._finish(self._follow(0.0, 0))
        else:
            t = 0.0
            for rest in self._rests.values():
                self._pieces.append(Profile(t, rest, -1, 0.0, kind='dwell', junction=0))
                t += rest
            self._finish(t)

    # -- junction speeds and profiles ----------------------------------------------------

    def _speed_cap(self, k: int) -> float:
        seg = self.segments[k]
        if seg.feed == math.inf:
            return seg.hard
        return min(seg.hard, seg.feed * self.feed_scale)

    def _junction_speeds(self, first: int, v_first: float | None = None) -> list[float]:
        """Junction speeds [m/s] from junction ``first`` to the end into ``_speeds``.

        ``v_first`` fixes the speed at ``first`` (the state the motion is in); None gives
        it its cap and the constraint of the segment after it.
        """
        segs = self.segments
        n = len(segs)
        caps = self._speeds
        scale = self.feed_scale
        static, feeds, stop = self._static_caps, self._feed_caps, self._stop_at
        for j in range(first, n + 1):
            if stop[j]:
                caps[j] = 0.0
            else:
                f = feeds[j] * scale
                c = static[j]
                caps[j] = f if f < c else c
        if v_first is not None:
            caps[first] = v_first
        lo = first if v_first is None else first + 1
        share = REACH_SHARE
        cruise = CRUISE_LENGTH_M
        for j in range(n - 1, lo - 1, -1):
            sj = segs[j]
            nxt = caps[j + 1]
            if caps[j] <= nxt:
                continue
            if sj.length < cruise:
                caps[j] = nxt
            else:
                r = nxt + share * (reachable_speed(nxt, sj.length, sj.acc, sj.jerk) - nxt)
                if r < caps[j]:
                    caps[j] = r
        for j in range(first, n):
            sj = segs[j]
            cur = caps[j]
            if caps[j + 1] <= cur:
                continue
            if sj.length < cruise:
                caps[j + 1] = cur
            else:
                r = cur + share * (reachable_speed(cur, sj.length, sj.acc, sj.jerk) - cur)
                if r < caps[j + 1]:
                    caps[j + 1] = r
        return caps

    def _follow(self, t: float, first: int) -> float:
        """Pieces of segments ``first`` on from rest in acceleration at the junction
        speeds; returns the end time. Dwells wait at their junctions.

        The S-curves of a run of feasible segments are solved at once (arrays); a
        segment whose speeds cannot be joined (only after a speed fixed by a re-timing)
        gets the end speed it can reach, and the speeds after it follow from there.
        """
        n = len(self.segments)
        j = first
        while j < n:
            t, bad = self._follow_run(t, j)
            if bad is None:
                break
            t = self._follow_one(t, bad)
            j = bad + 1
            while j < n and not self._joinable(j):  # a run of them (braking from above)
                t = self._follow_one(t, j)
                j += 1
        rests = self._rests
        if n in rests:
            self._pieces.append(Profile(t, rests[n], n - 1, self.segments[-1].length,
                                        kind='dwell', junction=n))
            t += rests[n]
        return t

    def _follow_run(self, t: float, a: int) -> tuple[float, int | None]:
        """Pieces from segment ``a`` on up to the first that needs :meth:`_follow_one`
        (returned, None: to the end)."""
        speeds = np.array(self._speeds[a:])
        v0, v1 = speeds[:-1], speeds[1:]
        length, acc, jerk = self._arr_len[a:], self._arr_acc[a:], self._arr_jerk[a:]
        cap = np.minimum(self._arr_hard[a:], self._arr_feed[a:] * self.feed_scale)
        cruise = (v0 == v1) & (v0 > 0.0) & (length < CRUISE_LENGTH_M)
        vmax = np.maximum(cap, v1)
        peak, coast, duration, infeasible = scurves(length, v0, np.minimum(v1, vmax), vmax,
                                                    acc, jerk)
        bad = np.flatnonzero((infeasible | (v0 > vmax)) & ~cruise)
        count = int(bad[0]) if len(bad) else len(v0)
        with np.errstate(divide='ignore', invalid='ignore'):
            duration = np.where(cruise, length / v0, duration)[:count]
        dwell = np.zeros(count)
        for jj, rest in self._rests.items():
            if a <= jj < a + count:
                dwell[jj - a] = rest
        ends = t + np.cumsum(dwell + duration)
        starts = (ends - duration).tolist()
        pieces = self._pieces
        lens, accs, jerks = length.tolist(), acc.tolist(), jerk.tolist()
        v0l, v1l, pkl, col, dul = (v0.tolist(), v1.tolist(), peak.tolist(), coast.tolist(),
                                   duration.tolist())
        crl, dwl = cruise.tolist(), dwell.tolist()
        known = SCurve.known
        for i in range(count):
            j = a + i
            if dwl[i]:
                pieces.append(Profile(starts[i] - dwl[i], dwl[i], j, 0.0, kind='dwell',
                                      junction=j))
            if crl[i]:
                pieces.append(Profile(starts[i], dul[i], j, 0.0, cruise=v0l[i], kind='cruise'))
            else:
                pieces.append(Profile(starts[i], dul[i], j, 0.0,
                                      known(lens[i], v0l[i], v1l[i], accs[i], jerks[i],
                                            pkl[i], col[i], dul[i])))
        t_end = float(ends[-1]) if count else t
        return t_end, (a + count if count < len(v0) else None)

    def _joinable(self, j: int) -> bool:
        """Whether segment j's junction speeds can be joined by :meth:`_follow_run`."""
        seg = self.segments[j]
        v0, v1 = self._speeds[j], self._speeds[j + 1]
        if v0 == v1 and v0 > 0.0 and seg.length < CRUISE_LENGTH_M:
            return True
        return (v0 <= max(self._speed_cap(j), v1)
                and change_distance(v0, v1, seg.acc, seg.jerk) <= seg.length)

    def _follow_one(self, t: float, j: int) -> float:
        """The piece of segment ``j`` (its dwell first) when its speeds cannot be joined
        as they are, or it starts above its speed cap."""
        rests = self._rests
        if j in rests:
            self._pieces.append(Profile(t, rests[j], j, 0.0, kind='dwell', junction=j))
            t += rests[j]
        seg = self.segments[j]
        v0, v1 = self._speeds[j], self._speeds[j + 1]
        length = seg.length
        if v0 == v1 and v0 > 0.0 and length < CRUISE_LENGTH_M:  # pragma: no cover
            self._pieces.append(Profile(t, length / v0, j, 0.0, cruise=v0, kind='cruise'))
            return t + length / v0
        if change_distance(v0, v1, seg.acc, seg.jerk) > length:
            # only after a speed fixed by a re-timing: the end speed it can reach
            v1 = (least_speed(v0, length, seg.acc, seg.jerk) if v1 < v0
                  else reachable_speed(v0, length, seg.acc, seg.jerk))
            if v1 > v0:
                v1 = v0 + REACH_SHARE * (v1 - v0)
            if v1 > 0.0 and self._stop_at[j + 1]:
                raise PlanError(f'{where(self._source(j))}: cannot re-time the motion '
                                f'here within the limits ({v1:.6g} m/s at a stop)')
            self._junction_speeds(j + 1, v1)
        curve = SCurve(length, v0, v1, max(self._speed_cap(j), v1), seg.acc, seg.jerk)
        self._pieces.append(Profile(t, curve.duration, j, 0.0, curve))
        return t + curve.duration

    def _finish(self, t: float) -> None:
        self.duration_s = t
        self._t0s = [p.t0 for p in self._pieces]
        self._last = 0

    def _source(self, k: int) -> Source:
        return self.program.moves[self.segments[k].move].source


@contextlib.contextmanager
def no_gc() -> Iterator[None]:
    """The cyclic garbage collector paused: planning makes ~10 objects per block, none
    in cycles, and the collector's passes over them cost up to a third of the time."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
