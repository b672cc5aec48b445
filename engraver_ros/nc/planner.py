"""Look-ahead planner: canonical moves -> a blended, jerk-limited tip motion within the limits.

The whole program is planned before it runs (so the look-ahead spans every segment, far
more than LinuxCNC's 50), in four steps:

1. geometry: every move becomes a primitive (a line or a helical arc, kept as an arc);
   under G64 a corner becomes a circular blend tangent to both curves, within the path
   tolerance P of the move before the corner, trimming at most half of either
   primitive (so neighbouring blends never overlap). Two lines: the closed form, the
   blend's middle at exactly P from both lines. A line and an arc, or two arcs, when
   they lie in one plane (no helix): the circle of radius rho tangent to both on the
   inside of the turn (its centre where the curves' offsets by rho meet), rho the
   largest (bisection) whose deviation from the programmed curves stays within
   0.999 P (measured along the blend, zoomed in on its largest value:
   :func:`~engraver_ros.nc.geometry.blend_corner`). Other corners keep their point: G61,
   a helix or a line leaving the arc's plane, corners that reverse or turn less than
   1e-7 rad, corners without room; they pass at the corner speed below; under G61.1
   every block ends at rest;
2. limits: per primitive, the largest speed, acceleration and jerk of the path
   parameter that keep the tip within the path limits and every rod within its rate and
   acceleration limits (through the IK, with a margin ROD_MARGIN; all primitives at
   once, vectorised): lines and programmed arcs from finite differences of the rod
   lengths along the path at samples every 2 mm (and 0.05 rad), short planar arcs (the
   blends) from the rods' gradient and Hessian in their plane at their middle (a bound
   over every direction of the plane); the same samples check the workspace before the
   run, and the first block whose planned path leaves it is named (file:line);
3. junction speeds: backward and forward passes with the S-curve's reach (a primitive
   starts and ends at rest in acceleration, so the reach over a primitive is a closed
   form); a primitive shorter than CRUISE_LENGTH_M is crossed at one speed;
4. profiles: per primitive, the time-optimal jerk-limited motion between its junction
   speeds, in closed form (:class:`~engraver_ros.nc.profile.SCurve`, solved for all
   primitives at once).

Corner speed of a kept corner: the velocity's direction jumps there by 2 v sin(phi/2).
The jump plus what the acceleration next to the corner adds in one control period dt
(at most J dt tangentially, a junction being at rest in acceleration, and v^2 kappa
across) is at most A dt, so the sampled velocity never changes between two samples by
more than the acceleration limit allows anywhere else; the rods' rate jumps by at most
their acceleration limit (the same share) times dt.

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
import contextlib
import gc
import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from ..core.kinematics import Kinematics
from ..core.params import MachineParams
from ..core.trajectory import TipSample, Trajectory
from ..core.validate import FloatArray, finite_float
from .geometry import (
    Arc,
    Line,
    Primitive,
    Vec3,
    blend_corner,
    corner_fillet,
    eval_arcs,
    eval_lines,
)
from .moves import ArcFeed, Dwell, Program, Source, StraightFeed, Traverse
from .profile import (
    Limits,
    PlanError,
    Profile,
    RuckigMotion,
    SCurve,
    change_distance,
    least_speed,
    reachable_speed,
    scurves,
    stop_profile,
    transit_profile,
)

__all__ = ['FEED_SCALE_RANGE', 'PlanError', 'PlannedPath', 'plan_program']

#: Feed override range [-]: 10 % to 200 %.
FEED_SCALE_RANGE = (0.1, 2.0)
#: Share of each rod limit the planner plans to: the bounds are sampled along each
#: primitive, the margin covers what lies between the samples.
ROD_MARGIN = 0.98
#: Share of the S-curve's reach a junction speed may use (of the change of speed: round-
#: off room for the closed form).
REACH_SHARE = 1.0 - 1e-6
#: A segment shorter than this [m] is crossed at one speed (its two junction speeds are
#: made equal): the S-curve has no room to change speed there.
CRUISE_LENGTH_M = 1.0e-4
#: Sample spacing along a primitive for its rod bounds and the workspace check [m, rad].
SAMPLE_STEP_M = 0.002
SAMPLE_STEP_RAD = 0.05
#: Step of the finite differences that give the rods' derivatives along the path [m].
FD_STEP_M = 1.0e-4
#: Shares of the acceleration bound tried for the tangential part (the rest is left to
#: the speed-squared terms of curvature and of the IK).
_TANGENTIAL_SHARES = (1.0, 0.7, 0.5, 0.3, 0.15)


class _Segment:
    """A primitive with its bounds: what the passes and the profiles need."""

    __slots__ = ('acc', 'feed', 'hard', 'jerk', 'length', 'move', 'prim')

    def __init__(self, prim: Primitive, move: int, feed: float, hard: float, acc: float,
                 jerk: float) -> None:
        self.prim = prim
        self.move = move
        self.feed = feed
        """The programmed speed cap [m/s] (inf for a rapid: only the hard limits apply)."""
        self.hard = hard
        """The speed cap of the limits [m/s]."""
        self.acc = acc
        self.jerk = jerk
        self.length = prim.length

    def __repr__(self) -> str:
        return (f'_Segment(move={self.move}, feed={self.feed!r}, hard={self.hard!r}, '
                f'acc={self.acc!r}, jerk={self.jerk!r}, prim={self.prim!r})')


IntArray = np.ndarray[Any, np.dtype[np.int64]]
_Raw = tuple[Primitive | None, int, float, str, float]  # prim, move, feed, mode, tolerance
_Prim = tuple[Primitive | None, int, float, str, bool]  # prim, move, feed, mode, tangent in


class PlannedPath(Trajectory):
    """The planned tip motion of a program: samples with analytic velocity and acceleration.

    ``sample(t)`` follows the base class (times before 0 sample the start); after the end
    the tip rests at the program's last point. :meth:`set_feed_scale`, :meth:`hold` and
    :meth:`resume` re-time the motion from a time on (the trajectory generator calls them
    at its next unpublished step).
    """

    kind = 'program'

    def __init__(self, program: Program, machine: MachineParams, period_s: float = 1e-3
                 ) -> None:
        self.program = program
        self.machine = machine
        self.period_s = float(period_s)
        self.kin = Kinematics(machine)
        self.feed_scale = 1.0
        self.held = False
        self.segments: list[_Segment] = []
        self._rests: dict[int, float] = {}  # junction index -> dwell [s] there
        self._stops: set[int] = set()       # junctions with a stop (exact stop, G61.1)
        self._corner_caps: dict[int, float] = {}
        self._pieces: list[Profile] = []
        self._t0s: list[float] = []
        self._last = 0  # the piece sampled last (samples come in order)
        self._seed = 0.0  # re-timing: an end speed of the current segment known reachable
        start = program.start_m
        self._start: Vec3 = (float(start[0]), float(start[1]), float(start[2]))
        self.duration_s = 0.0
        with _no_gc():
            self._plan()

    def _plan(self) -> None:
        self._build()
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

    # -- geometry and bounds -------------------------------------------------------------

    def _build(self) -> None:
        moves = self.program.moves
        raw: list[_Raw] = []
        position = self._start
        for index, move in enumerate(moves):
            if isinstance(move, Dwell):
                raw.append((None, index, move.duration_s, 'dwell', 0.0))
                continue
            if not isinstance(move, (Traverse, StraightFeed, ArcFeed)):
                continue
            start = move.start_m
            if start != position and math.dist(start, position) > 1e-9:
                raise PlanError(f'{_where(move.source)}: move starts at {list(start)} m, '
                                f'not where the previous one ended ({list(position)} m)')
            prim: Primitive | None
            if isinstance(move, ArcFeed):
                prim = Arc.make(start, move.end_m, move.center_m, move.normal,
                                move.angle_rad, index)
            else:
                prim = Line.between(start, move.end_m, index)
            position = move.end_m
            if prim is None:
                continue
            if isinstance(move, Traverse):
                feed = math.inf
            elif move.duration_s is not None:
                feed = prim.length / move.duration_s
            else:
                assert move.feed_m_s is not None
                feed = move.feed_m_s
            path = move.path
            tol = path.tolerance_m if path.mode == 'G64' else 0.0
            raw.append((prim, index, feed, path.mode, tol))
        self._bound(self._blend(raw))

    def _blend(self, raw: list[_Raw]) -> list[_Prim]:
        """Trim corners under G64 into blends; the primitives in order, dwells as None,
        each with whether it starts tangent to the one before by construction."""
        trims = [[0.0, 0.0] for _ in raw]  # (start, end) trim of each primitive [m]
        blends: dict[int, Arc] = {}
        for i in range(len(raw) - 1):
            pa, move, _, mode, tol = raw[i]
            pb = raw[i + 1][0]
            if pa is None or pb is None or mode != 'G64' or tol <= 0.0:
                continue
            if type(pa) is Line and type(pb) is Line:
                la, lb = pa.length, pb.length
                fillet = corner_fillet(pa.point(la), pa.direction, pb.direction, tol,
                                       0.5 * (la if la < lb else lb))
                if fillet is None:
                    continue
                trim_a = trim_b = fillet[0]
                arc = fillet[1]
            else:
                got = blend_corner(pa, pb, tol, 0.5 * pa.length, 0.5 * pb.length)
                if got is None:
                    continue
                trim_a, trim_b, arc = got
            trims[i][1], trims[i + 1][0] = trim_a, trim_b
            arc.move = move
            blends[i] = arc
        out: list[_Prim] = []
        after_blend = False
        for i, (prim, move, feed, mode, _tol) in enumerate(raw):
            if prim is None:
                out.append((None, move, feed, 'dwell', False))
                after_blend = False
                continue
            t0, t1 = trims[i]
            if t0 or t1:
                part = prim.sub(t0, prim.length - t1)
                if part is not None and part.length > 1e-7:
                    out.append((part, move, feed, mode, after_blend))
                    after_blend = False
            else:
                out.append((prim, move, feed, mode, after_blend))
                after_blend = False
            if i in blends:
                out.append((blends[i], move, min(feed, raw[i + 1][2]), 'blend', True))
                after_blend = True
        return out

    def _bound(self, prims: list[_Prim]) -> None:
        """Each primitive's speed, acceleration and jerk bounds; the workspace check."""
        m = self.machine
        motion = [(p, mv, f) for p, mv, f, _, _ in prims if p is not None]
        if not motion:
            self._layout(prims, [])
            return
        count = len(motion)
        # samples: lines and long arcs along their length (direction derivatives), short
        # planar arcs (the blends) at their middle (bounds over every direction of their
        # plane)
        line_ix: list[int] = []
        arc_ix: list[int] = []
        arc_n: list[int] = []
        small_ix: list[int] = []
        lengths = [p.length for p, _, _ in motion]
        speed = np.ones(count)
        curv = np.zeros(count)
        step, step_rad = SAMPLE_STEP_M, SAMPLE_STEP_RAD
        for k, (prim, _, _) in enumerate(motion):
            if type(prim) is Line:
                line_ix.append(k)
                continue
            assert isinstance(prim, Arc)
            speed[k] = prim.speed_max
            curv[k] = prim.curvature_max
            if prim.length <= step and prim.planar:
                small_ix.append(k)
            else:
                arc_ix.append(k)
                arc_n.append(max(math.ceil(prim.length / step), math.ceil(prim.angle / step_rad),
                                 4))
        length_arr = np.array(lengths)
        g1 = np.zeros((count, 3))
        g2 = np.zeros((count, 3))
        first_bad = np.full(count, -1, dtype=np.int64)  # a sample outside, per primitive
        tips: dict[int, FloatArray] = {}
        if line_ix:
            lines = [motion[k][0] for k in line_ix]
            which = np.array(line_ix)
            line_len = length_arr[which]
            idx, s = _sample_params(line_len, np.maximum(np.ceil(line_len / step), 1.0)
                                    .astype(np.int64))
            p, d1, d2 = eval_lines(np.array([p.start_m for p in lines]),  # type: ignore[attr-defined]
                                   np.array([p.direction for p in lines]), idx, s)  # type: ignore[attr-defined]
            self._sampled_bounds(which, idx, p, d1, d2, g1, g2, first_bad, tips)
        if arc_ix:
            arcs = [motion[k][0] for k in arc_ix]
            which = np.array(arc_ix)
            idx, s = _sample_params(length_arr[which], np.array(arc_n))
            p, d1, d2 = eval_arcs(arcs, idx, s)  # type: ignore[arg-type]
            self._sampled_bounds(which, idx, p, d1, d2, g1, g2, first_bad, tips)
        if small_ix:
            self._planar_bounds([motion[k][0] for k in small_ix], np.array(small_ix), g1, g2,  # type: ignore[misc]
                                first_bad, tips)
        bad = np.flatnonzero(first_bad >= 0)
        if len(bad):
            k = int(bad[0])
            move = self.program.moves[motion[k][1]]
            tip = tips[k]
            raise PlanError(f'{_where(move.source)}: the path leaves the workspace at '
                            f'{[round(float(x), 6) for x in tip]} m in base_link '
                            f'({self._why_outside(tip)})')
        feed = np.array([f for _, _, f in motion])
        hard, acc = _speed_bounds(m, speed, curv, g1, g2, feed)
        jerk = m.path_jerk_max_m_s3 / speed
        segs = [_Segment(prim, mv, f, h, a, j) for (prim, mv, f), h, a, j
                in zip(motion, hard.tolist(), acc.tolist(), jerk.tolist(), strict=True)]
        self._arr_len = length_arr
        self._arr_acc, self._arr_jerk, self._arr_hard, self._arr_feed = acc, jerk, hard, feed
        self._layout(prims, segs)

    def _sampled_bounds(self, which: IntArray, idx: IntArray, p: FloatArray,
                        d1: FloatArray, d2: FloatArray, g1: FloatArray, g2: FloatArray,
                        first_bad: IntArray, tips: dict[int, FloatArray]) -> None:
        """|dq/ds|, |d2q/ds2| of the rods at samples p (derivatives d1, d2 along the path)
        maximised per primitive into g1, g2 (rows ``which``); the workspace at each sample.

        Finite differences along the second-order Taylor curve p + e p' + e^2/2 p'' (the
        first and second derivatives of q along it are q' and q'').
        """
        kin = self.kin
        h = FD_STEP_M
        n = len(p)
        pts = np.concatenate((p, p + h * d1 + 0.5 * h * h * d2, p - h * d1 + 0.5 * h * h * d2))
        poses = kin.poses_of_tips(pts)
        q = kin.rod_lengths_of_poses(poses)
        q0, qp, qm = q[:n], q[n:2 * n], q[2 * n:]
        dq = np.abs(qp - qm) / (2.0 * h)
        ddq = np.abs(qp - 2.0 * q0 + qm) / (h * h)
        starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
        g1[which] = np.maximum.reduceat(dq, starts, axis=0)
        g2[which] = np.maximum.reduceat(ddq, starts, axis=0)
        self._check_workspace(which, idx, p, poses[:n], first_bad, tips)

    def _planar_bounds(self, arcs: list[Arc], which: IntArray, g1: FloatArray,
                       g2: FloatArray, first_bad: IntArray, tips: dict[int, FloatArray]
                       ) -> None:
        """Bounds of short planar arcs from the rods' first and second derivatives in the
        arc's plane at its middle: |q'| <= |grad q in the plane|, |q''| <= the largest
        |eigenvalue| of the plane's Hessian + curvature |grad q in the plane|."""
        kin = self.kin
        h = FD_STEP_M
        n = len(arcs)
        ea = np.array([a.e1 for a in arcs])
        eb = np.array([a.e2 for a in arcs])
        mid = eval_arcs(arcs, np.arange(n), 0.5 * np.array([a.length for a in arcs]))[0]
        r2 = 1.0 / math.sqrt(2.0)
        offsets = [np.zeros_like(ea), h * ea, -h * ea, h * eb, -h * eb,
                   h * r2 * (ea + eb), -h * r2 * (ea + eb), h * r2 * (ea - eb),
                   -h * r2 * (ea - eb)]
        pts = np.concatenate([mid + o for o in offsets])
        poses = kin.poses_of_tips(pts)
        q = kin.rod_lengths_of_poses(poses).reshape(9, n, 3)
        q0 = q[0]
        ja = (q[1] - q[2]) / (2.0 * h)
        jb = (q[3] - q[4]) / (2.0 * h)
        haa = (q[1] - 2.0 * q0 + q[2]) / (h * h)
        hbb = (q[3] - 2.0 * q0 + q[4]) / (h * h)
        # second derivative along (ea + eb)/sqrt2 and (ea - eb)/sqrt2: (haa + hbb)/2 +- hab
        hab = ((q[5] - 2.0 * q0 + q[6]) - (q[7] - 2.0 * q0 + q[8])) / (2.0 * h * h)
        grad = np.hypot(ja, jb)
        spectral = np.abs(0.5 * (haa + hbb)) + np.hypot(0.5 * (haa - hbb), hab)
        curv = np.array([a.curvature_max for a in arcs])[:, None]
        g1[which] = grad
        g2[which] = spectral + curv * grad
        self._check_workspace(which, np.arange(n), mid, poses[:n], first_bad, tips)

    def _check_workspace(self, which: IntArray, idx: IntArray, p: FloatArray,
                         poses: FloatArray, first_bad: IntArray,
                         tips: dict[int, FloatArray]) -> None:
        bad = self.kin.workspace_violations(poses)
        if not np.any(bad):
            return
        for i in np.flatnonzero(bad):
            k = int(which[idx[i]])
            if first_bad[k] < 0:
                first_bad[k] = i
                tips[k] = p[i]

    def _why_outside(self, tip: FloatArray) -> str:
        try:
            self.kin.tip_to_pose(tip)
        except ValueError as err:
            return str(err)
        return 'between two samples'  # pragma: no cover - the samples found it

    def _layout(self, prims: list[_Prim], segs: list[_Segment]) -> None:
        """Order the segments; junction j is before segment j (j = len: the end)."""
        self.segments = segs
        k = 0
        prev_mode = ''
        prev_prim: Primitive | None = None
        for prim, _move, feed, mode, smooth in prims:
            if prim is None:
                self._rests[k] = self._rests.get(k, 0.0) + feed
                self._stops.add(k)
                prev_prim = None
                continue
            if prev_mode == 'G61.1':
                self._stops.add(k)
            elif prev_prim is not None and not smooth:
                t_in, t_out = prev_prim.tangent_end(), prim.tangent_start()
                c = t_in[0] * t_out[0] + t_in[1] * t_out[1] + t_in[2] * t_out[2]
                if c < 1.0 - 1e-15:
                    phi = math.acos(max(-1.0, c))
                    if phi > 1e-9:
                        self._corner_caps[k] = self._corner_speed(phi, k)
            prev_prim, prev_mode = prim, mode
            k += 1
        self._stops.add(0)
        self._stops.add(len(segs))

    def _corner_speed(self, phi: float, k: int) -> float:
        """Speed [m/s] at a corner that keeps its point.

        The velocity's direction jumps there, by 2 v sin(phi / 2). Within one control
        period dt that jump and the acceleration next to the corner (at most J dt
        tangentially, a junction being at rest in acceleration, plus v^2 kappa across)
        change the velocity by at most A dt: the velocity then changes between two
        samples no more than the acceleration limit allows anywhere else. The rods' rate
        jumps too: by at most their acceleration limit (with the same share) times dt.
        """
        m = self.machine
        a, b = self.segments[k - 1], self.segments[k]
        dt = self.period_s
        acc = m.path_acceleration_max_m_s2
        share = max(1.0 - m.path_jerk_max_m_s3 * dt / acc, 0.0)
        chord = 2.0 * math.sin(0.5 * phi)
        cap = share * acc * dt / chord
        kappa = max(a.prim.curvature_max, b.prim.curvature_max)
        cap = max(share * acc - cap * cap * kappa, 0.0) * dt / chord
        tip = np.array(a.prim.end)
        # the rods' rate per unit tip speed on each side of the corner
        d_in = np.array(a.prim.at(a.prim.length)[1])
        d_out = np.array(b.prim.at(0.0)[1])
        h = FD_STEP_M
        q = self.kin.rod_lengths_of_poses(self.kin.poses_of_tips(
            np.array([tip - h * d_in, tip, tip + h * d_out])))
        jump = np.abs((q[2] - q[1]) - (q[1] - q[0])) / h
        if np.any(jump > 0):
            cap = min(cap, float(np.min(m.rod_acceleration_max_m_s2 * ROD_MARGIN * share
                                        * dt / np.maximum(jump, 1e-300))))
        return cap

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
                raise PlanError(f'{_where(self._source(j))}: cannot re-time the motion '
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
        with _no_gc():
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
                raise PlanError(f'{_where(self._source(k))}: cannot re-time the motion here '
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
            raise PlanError(f'{_where(self._source(k))}: cannot re-time the motion here')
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


@contextlib.contextmanager
def _no_gc() -> Iterator[None]:
    """The cyclic garbage collector paused: planning makes ~10 objects per block, none
    in cycles, and the collector's passes over them cost up to a third of the time."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _sample_params(lengths: FloatArray, intervals: IntArray) -> tuple[IntArray, FloatArray]:
    """(primitive index, parameter) of every sample: intervals + 1 per primitive, evenly
    spaced over its length, ends included."""
    counts = intervals + 1
    idx = np.repeat(np.arange(len(lengths)), counts)
    first = np.concatenate(([0], np.cumsum(counts)[:-1]))
    local = np.arange(int(counts.sum())) - first[idx]
    return idx, lengths[idx] * local / intervals[idx]


def _speed_bounds(m: MachineParams, speed: FloatArray, curv: FloatArray, g1: FloatArray,
                  g2: FloatArray, feed: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Each primitive's speed cap and tangential acceleration bound [m/s, m/s^2].

    Speed: |p'| v <= path speed, |q'| v <= rod rate. Acceleration of the path parameter
    a: |p'| |a| + |p''| v^2 <= path acceleration and |q'| |a| + |q''| v^2 <= rod
    acceleration, the tangential share of the bound taken from _TANGENTIAL_SHARES (the
    largest that leaves the speed at its cap or the feed).
    """
    v_rod = m.rod_velocity_max_m_s * ROD_MARGIN
    a_rod = m.rod_acceleration_max_m_s2 * ROD_MARGIN
    with np.errstate(divide='ignore', invalid='ignore'):
        v_caps = np.minimum(m.path_velocity_max_m_s / speed, np.min(v_rod / g1, axis=1))
        a_full = np.minimum(m.path_acceleration_max_m_s2 / speed, np.min(a_rod / g1, axis=1))
        best_v = np.full(len(speed), -1.0)
        best_a = np.zeros(len(speed))
        done = np.zeros(len(speed), dtype=bool)
        want = np.minimum(v_caps, feed)
        for share in _TANGENTIAL_SHARES:
            acc = share * a_full
            room = np.where(curv > 0, (m.path_acceleration_max_m_s2 - speed * acc) / curv,
                            np.inf)
            rod_room = np.where(g2 > 0, (a_rod - g1 * acc[:, None]) / g2, np.inf)
            room = np.minimum(room, np.min(rod_room, axis=1))
            v_acc = np.sqrt(np.maximum(room, 0.0))
            v = np.minimum(v_caps, v_acc)
            better = ~done & ((best_v < 0) | (v > best_v * 1.0001))
            best_v = np.where(better, v, best_v)
            best_a = np.where(better, acc, best_a)
            done |= v_acc >= want
    return best_v, best_a


def _where(source: Source) -> str:
    return f'{source.file}:{source.line}'


def plan_program(program: Program, machine: MachineParams, period_s: float = 1e-3
                 ) -> PlannedPath:
    """Plan ``program`` for ``machine`` at the control period ``period_s`` [s].

    Raises:
        PlanError: a move leaves the workspace (named with its file and line) or cannot be
            made within the limits.
    """
    return PlannedPath(program, machine, period_s)
