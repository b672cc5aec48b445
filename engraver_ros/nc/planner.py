"""Look-ahead planner: canonical moves -> a blended, jerk-limited tip motion within the limits.

The whole program is planned before it runs (so the look-ahead spans every segment, far
more than LinuxCNC's 50), in four steps:

1. geometry: every move becomes a primitive (a line or a helical arc, kept as an arc);
   under G64 a corner between two lines becomes a circular blend within the path
   tolerance; other corners keep their point and pass at the corner speed below;
2. limits: per primitive, the largest speed, acceleration and jerk of the path
   parameter that keep the tip within the path limits and every rod within its rate and
   acceleration limits (through the IK, sampled along the primitive, with a margin);
3. junction speeds: backward and forward passes with the S-curve's reach (a primitive
   starts and ends at rest in acceleration);
4. profiles: per primitive, ruckig's time-optimal jerk-limited motion between its
   junction speeds.

The motion can be re-timed while it runs (feed override, feed hold and resume) from any
sample time on: the new motion starts from the state (position, speed, acceleration) the
old one has there, so the change is smooth and every limit still holds.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..core.kinematics import Kinematics
from ..core.params import MachineParams
from ..core.trajectory import Trajectory
from ..core.validate import FloatArray
from .geometry import Arc, Line, Primitive, corner_fillet, deflection_rad
from .moves import ArcFeed, Dwell, Program, Source, StraightFeed, Traverse
from .profile import Limits, PlanError, Profile, reachable_speed, stop_profile, transit_profile

__all__ = ['FEED_SCALE_RANGE', 'PlanError', 'PlannedPath', 'plan_program']

#: Feed override range [-]: 10 % to 200 %.
FEED_SCALE_RANGE = (0.1, 2.0)
#: Share of each rod limit the planner plans to: the bounds are sampled along each
#: primitive, the margin covers what lies between the samples.
ROD_MARGIN = 0.98
#: Junction speeds stay this far below the S-curve's reach (round-off room for ruckig).
REACH_MARGIN = 0.999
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


@dataclass(frozen=True)
class _Segment:
    """A primitive with its bounds: what the passes and the profiles need."""

    prim: Primitive
    move: int
    feed: float
    """The programmed speed cap [m/s] (inf for a rapid: only the hard limits apply)."""
    hard: float
    """The speed cap of the limits [m/s]."""
    acc: float
    jerk: float


def _rod_bounds(kin: Kinematics, p: FloatArray, d1: FloatArray, d2: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """|dq/ds|, |d2q/ds2| of the rods at each sample, and the poses there.

    Finite differences along the second-order Taylor curve p + e p' + e^2/2 p'' (the
    first and second derivatives of q along it are q' and q'').
    """
    h = FD_STEP_M
    plus = p + h * d1 + 0.5 * h * h * d2
    minus = p - h * d1 + 0.5 * h * h * d2
    poses = kin.poses_of_tips(p)
    q0 = kin.rod_lengths_of_poses(poses)
    qp = kin.rod_lengths_of_poses(kin.poses_of_tips(plus))
    qm = kin.rod_lengths_of_poses(kin.poses_of_tips(minus))
    return np.abs(qp - qm) / (2.0 * h), np.abs(qp - 2.0 * q0 + qm) / (h * h), poses


def _sample_points(prim: Primitive) -> FloatArray:
    n = math.ceil(prim.length / SAMPLE_STEP_M)
    if isinstance(prim, Arc):
        n = max(n, math.ceil(prim.angle / SAMPLE_STEP_RAD))
    return np.linspace(0.0, prim.length, max(n, 4) + 1)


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
        self._build()
        self._pieces: list[Profile] = []
        self._t0s: list[float] = []
        if self.segments:
            self._replan(0, 0.0, 0, 0.0, 0.0, 0.0, rest_first=True)
        else:
            self._finish(sum(self._rests.values()))

    # -- geometry and bounds -------------------------------------------------------------

    def _build(self) -> None:
        moves = self.program.moves
        m = self.machine
        raw: list[tuple[Primitive, int, float, str, float]] = []  # prim, move, feed, mode, tol
        position = np.array(self.program.start_m, dtype=float)
        for index, move in enumerate(moves):
            if isinstance(move, Dwell):
                raw.append((None, index, move.duration_s, 'dwell', 0.0))  # type: ignore[arg-type]
                continue
            if not isinstance(move, (Traverse, StraightFeed, ArcFeed)):
                continue
            start = np.array(move.start_m, dtype=float)
            if float(np.linalg.norm(start - position)) > 1e-9:
                raise PlanError(f'{_where(move.source)}: move starts at {start.tolist()} m, '
                                f'not where the previous one ended ({position.tolist()} m)')
            prim: Primitive | None
            if isinstance(move, ArcFeed):
                prim = Arc.make(start, np.array(move.end_m), np.array(move.center_m),
                                np.array(move.normal), move.angle_rad, index)
            else:
                prim = Line.between(start, np.array(move.end_m), index)
            position = np.array(move.end_m, dtype=float)
            if prim is None:
                continue
            if isinstance(move, Traverse):
                feed = math.inf
            elif move.duration_s is not None:
                feed = prim.length / move.duration_s
            else:
                assert move.feed_m_s is not None
                feed = move.feed_m_s
            tol = move.path.tolerance_m if move.path.mode == 'G64' else 0.0
            raw.append((prim, index, feed, move.path.mode, tol))
        prims = self._blend(raw)
        self._bound(prims, m)

    def _blend(self, raw: list[tuple[Primitive, int, float, str, float]]
               ) -> list[tuple[Primitive | None, int, float, str]]:
        """Trim line corners under G64 into fillets; mark stops, dwells and corner caps."""
        out: list[tuple[Primitive | None, int, float, str]] = []
        trims = [[0.0, 0.0] for _ in raw]  # (start, end) trim of each line [m]
        fillets: dict[int, Arc] = {}
        for i in range(len(raw) - 1):
            a, b = raw[i], raw[i + 1]
            if a[0] is None or b[0] is None or a[3] != 'G64' or a[4] <= 0.0:
                continue
            if not (isinstance(a[0], Line) and isinstance(b[0], Line)):
                continue
            ta, tb = np.array(a[0].direction), np.array(b[0].direction)
            cap = 0.5 * min(a[0].length, b[0].length)
            fillet = corner_fillet(a[0].end, ta, tb, a[4], cap)
            if fillet is None:
                continue
            tangent, arc = fillet
            trims[i][1], trims[i + 1][0] = tangent, tangent
            fillets[i] = Arc(**{**arc.__dict__, 'move': a[1]})
        for i, (prim, move, feed, mode, _tol) in enumerate(raw):
            if prim is None:
                out.append((None, move, feed, 'dwell'))
                continue
            if isinstance(prim, Line) and (trims[i][0] or trims[i][1]):
                u = np.array(prim.direction)
                s0, s1 = trims[i][0], prim.length - trims[i][1]
                start = np.array(prim.start_m) + s0 * u
                line = Line.between(start, np.array(prim.start_m) + s1 * u, move)
                if line is not None and line.length > 1e-7:
                    out.append((line, move, feed, mode))
            else:
                out.append((prim, move, feed, mode))
            if i in fillets:
                nxt_feed = raw[i + 1][2]
                out.append((fillets[i], move, min(feed, nxt_feed), 'blend'))
        return out

    def _bound(self, prims: list[tuple[Primitive | None, int, float, str]],
               m: MachineParams) -> None:
        motion = [(p, mv, f, mode) for p, mv, f, mode in prims if p is not None]
        if not motion:
            self._layout(prims, [])
            return
        samples = [_sample_points(p) for p, _, _, _ in motion]
        counts = np.array([len(s) for s in samples])
        offsets = np.concatenate(([0], np.cumsum(counts)[:-1]))
        pts, d1s, d2s = [], [], []
        for (prim, _, _, _), s in zip(motion, samples, strict=True):
            p, d1, d2 = prim.eval_many(s)
            pts.append(p)
            d1s.append(d1)
            d2s.append(d2)
        p_all, d1_all, d2_all = np.vstack(pts), np.vstack(d1s), np.vstack(d2s)
        dq, ddq, poses = _rod_bounds(self.kin, p_all, d1_all, d2_all)
        bad = self.kin.workspace_violations(poses)
        if np.any(bad):
            first = int(np.argmax(bad))
            k = int(np.searchsorted(offsets, first, side='right') - 1)
            move = self.program.moves[motion[k][1]]
            tip = p_all[first]
            why = self._why_outside(tip)
            raise PlanError(f'{_where(move.source)}: the path leaves the workspace at '
                            f'{[round(float(x), 6) for x in tip]} m in base_link ({why})')
        dq_max = np.maximum.reduceat(dq, offsets, axis=0)
        ddq_max = np.maximum.reduceat(ddq, offsets, axis=0)
        v_rod, a_rod = m.rod_velocity_max_m_s * ROD_MARGIN, m.rod_acceleration_max_m_s2 * ROD_MARGIN
        segs: list[_Segment] = []
        for k, (prim, move, feed, _mode) in enumerate(motion):
            speed, curv = prim.speed_max, prim.curvature_max
            g1, g2 = dq_max[k], ddq_max[k]
            with np.errstate(divide='ignore'):
                v_caps = min(m.path_velocity_max_m_s / speed, float(np.min(v_rod / g1)))
                a_full = min(m.path_acceleration_max_m_s2 / speed, float(np.min(a_rod / g1)))
            best: tuple[float, float] | None = None
            for share in _TANGENTIAL_SHARES:
                acc = share * a_full
                room = [((m.path_acceleration_max_m_s2 - speed * acc) / curv) if curv > 0
                        else math.inf]
                for j in range(3):
                    room.append((a_rod - g1[j] * acc) / g2[j] if g2[j] > 0 else math.inf)
                v_acc = math.sqrt(max(min(room), 0.0))
                v = min(v_caps, v_acc)
                if best is None or v > best[0] * 1.0001:
                    best = (v, acc)
                if v_acc >= min(v_caps, feed):
                    break
            assert best is not None
            hard, acc = best
            segs.append(_Segment(prim, move, feed, hard, acc, m.path_jerk_max_m_s3 / speed))
        self._layout(prims, segs)

    def _why_outside(self, tip: FloatArray) -> str:
        try:
            self.kin.tip_to_pose(tip)
        except ValueError as err:
            return str(err)
        return 'between two samples'  # pragma: no cover - the samples found it

    def _layout(self, prims: list[tuple[Primitive | None, int, float, str]],
                segs: list[_Segment]) -> None:
        """Order the segments; junction j is before segment j (j = len: the end)."""
        self.segments = segs
        k = 0
        prev_mode = ''
        prev_prim: Primitive | None = None
        for prim, _move, feed, mode in prims:
            if prim is None:
                self._rests[k] = self._rests.get(k, 0.0) + feed
                self._stops.add(k)
                prev_prim = None
                continue
            if prev_mode == 'G61.1':
                self._stops.add(k)
            if prev_prim is not None and k > 0:
                phi = deflection_rad(prev_prim.tangent(prev_prim.length), prim.tangent(0.0))
                if phi > 1e-9:
                    self._corner_caps[k] = self._corner_speed(phi, k)
            prev_prim, prev_mode = prim, mode
            k += 1
        self._stops.add(0)
        self._stops.add(len(segs))

    def _corner_speed(self, phi: float, k: int) -> float:
        """Speed [m/s] at a corner that keeps its point: the velocity's jump there is at
        most what the acceleration limits give in one control period (tip and rods)."""
        m = self.machine
        a, b = self.segments[k - 1], self.segments[k]
        tip = a.prim.end
        # the rods' rate per unit tip speed on each side of the corner
        d_in = a.prim.eval(a.prim.length)[1]
        d_out = b.prim.eval(0.0)[1]
        h = FD_STEP_M
        q_in = self.kin.rod_lengths_of_poses(self.kin.poses_of_tips(
            np.array([tip - h * d_in, tip])))
        q_out = self.kin.rod_lengths_of_poses(self.kin.poses_of_tips(
            np.array([tip, tip + h * d_out])))
        jump = np.abs((q_out[1] - q_out[0]) - (q_in[1] - q_in[0])) / h
        cap = m.path_acceleration_max_m_s2 * self.period_s / (2.0 * math.sin(0.5 * phi))
        if np.any(jump > 0):
            cap = min(cap, float(np.min(m.rod_acceleration_max_m_s2 * ROD_MARGIN
                                        * self.period_s / np.maximum(jump, 1e-300))))
        return cap

    # -- junction speeds and profiles ----------------------------------------------------

    def _speed_cap(self, k: int) -> float:
        seg = self.segments[k]
        if math.isinf(seg.feed):
            return seg.hard
        return min(seg.hard, seg.feed * self.feed_scale)

    def _junction_speeds(self, first: int, v_first: float | None = None) -> list[float]:
        """Junction speeds [m/s] from junction ``first`` to the end (the earlier ones 0).

        ``v_first`` fixes the speed at ``first`` (the state the motion is in); None gives
        it its cap. When held every junction is a stop.
        """
        n = len(self.segments)
        caps = [0.0] * (n + 1)
        for j in range(max(first, 1), n):
            if j in self._stops or self.held:
                continue
            c = min(self._speed_cap(j - 1), self._speed_cap(j))
            caps[j] = min(c, self._corner_caps.get(j, math.inf))
        if v_first is not None:
            caps[first] = v_first
        for j in range(n - 1, first, -1):
            sj = self.segments[j]
            if sj.prim.length < CRUISE_LENGTH_M:
                caps[j] = min(caps[j], caps[j + 1])
            else:
                caps[j] = min(caps[j], REACH_MARGIN * reachable_speed(
                    caps[j + 1], sj.prim.length, sj.acc, sj.jerk))
        for j in range(first, n):
            sj = self.segments[j]
            if sj.prim.length < CRUISE_LENGTH_M and j > first:
                caps[j + 1] = min(caps[j + 1], caps[j])
            else:
                caps[j + 1] = min(caps[j + 1], REACH_MARGIN * reachable_speed(
                    caps[j], sj.prim.length, sj.acc, sj.jerk))
        return caps

    def _limits(self, k: int, v: float = 0.0) -> Limits:
        """Segment k's bounds; a speed above its cap (after a lower override) is allowed
        as the start of a braking motion."""
        seg = self.segments[k]
        return Limits(max(self._speed_cap(k), 0.0), seg.acc, seg.jerk)

    def _replan(self, piece: int, t: float, k: int, s: float, v: float, a: float,
                rest_first: bool = False) -> None:
        """Replace the pieces from index ``piece`` by the motion from time ``t`` at
        position ``s`` of segment ``k``, speed ``v``, acceleration ``a``.

        Each segment goes to its end speed from the passes; when the state it starts in
        cannot reach that speed in time (after an override or a hold), it ends at the
        least speed it can, and the later speeds follow from there. When held, the motion
        rests at the first junction it reaches at rest.
        """
        del self._pieces[piece:]
        n = len(self.segments)
        if rest_first and k in self._rests:
            t = self._rest(t, k, self._rests[k])
        speeds = self._junction_speeds(k + 1)
        for j in range(k, n):
            if j > k and j in self._rests and not self.held:
                t = self._rest(t, j, self._rests[j])
            seg = self.segments[j]
            s0, v0, a0 = (s, v, a) if j == k else (0.0, speeds[j], 0.0)
            if a0 == 0.0 and v0 > 0.0 and v0 == speeds[j + 1] and (
                    seg.prim.length < CRUISE_LENGTH_M):
                duration = (seg.prim.length - s0) / v0
                self._pieces.append(Profile(t, duration, j, s0, None, cruise=v0))
                t += duration
                continue
            traj = transit_profile(self._limits(j), s0, v0, a0, seg.prim.length,
                                   speeds[j + 1])
            if traj is None:
                traj, v_end = self._least_end(j, s0, v0, a0, speeds[j + 1])
                if j + 1 < n and v_end > self.segments[j + 1].hard:
                    raise PlanError(f'{_where(self._source(j))}: cannot re-time the motion '
                                    f'here within the limits ({v_end:.6g} m/s at the end)')
                speeds = speeds[:j + 1] + self._junction_speeds(j + 1, v_end)[j + 1:]
            t = self._append(t, j, traj)
            if self.held and speeds[j + 1] == 0.0:
                self._pieces.append(Profile(t, math.inf, j, seg.prim.length, None))
                self._finish(math.inf)
                return
        if n in self._rests:
            t = self._rest(t, n, self._rests[n])
        self._finish(t)

    def _least_end(self, k: int, s: float, v: float, a: float, v_end: float
                   ) -> tuple[object, float]:
        """The least end speed of segment ``k`` reachable from (s, v, a), and its motion."""
        seg = self.segments[k]
        limits = Limits(max(self._speed_cap(k), v, seg.hard), seg.acc, seg.jerk)
        hi = max(v_end, v, 1e-6)
        traj = None
        for _ in range(60):
            traj = transit_profile(limits, s, v, a, seg.prim.length, hi)
            if traj is not None:
                break
            hi *= 1.25
        if traj is None:
            raise PlanError(f'{_where(self._source(k))}: cannot re-time the motion here')
        lo = v_end
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            trial = transit_profile(limits, s, v, a, seg.prim.length, mid)
            if trial is None:
                lo = mid
            else:
                hi, traj = mid, trial
        return traj, hi

    def _append(self, t: float, k: int, traj: object) -> float:
        duration = float(traj.duration)  # type: ignore[attr-defined]
        self._pieces.append(Profile(t, duration, k, 0.0, traj))  # type: ignore[arg-type]
        return t + duration

    def _rest(self, t: float, k: int, duration: float) -> float:
        """A rest of ``duration`` at junction k (before segment k; k = n: the end)."""
        n = len(self.segments)
        prim, s = (k, 0.0) if k < n else (n - 1, self.segments[-1].prim.length)
        self._pieces.append(Profile(t, duration, prim, s, None))
        return t + duration

    def _finish(self, t: float) -> None:
        self.duration_s = t
        self._t0s = [p.t0 for p in self._pieces]

    def _source(self, k: int) -> Source:
        return self.program.moves[self.segments[k].move].source  # type: ignore[union-attr]

    # -- sampling ------------------------------------------------------------------------

    def _piece_at(self, t: float) -> int:
        return max(bisect.bisect_right(self._t0s, t) - 1, 0)

    def path_state(self, t: float) -> tuple[int, float, float, float]:
        """Segment index, position along it [m], speed [m/s], acceleration [m/s^2] at t."""
        if not self._pieces:
            return -1, 0.0, 0.0, 0.0
        piece = self._pieces[self._piece_at(t)]
        if t >= self.duration_s and math.isfinite(self.duration_s):
            last = self._pieces[-1]
            seg = self.segments[last.primitive] if self.segments else None
            return last.primitive, (seg.prim.length if seg else 0.0), 0.0, 0.0
        s, v, a = piece.at(t)
        return piece.primitive, s, v, a

    def _eval(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        k, s, v, a = self.path_state(t)
        if k < 0:
            return np.array(self.program.start_m, dtype=float), np.zeros(3), np.zeros(3)
        p, d1, d2 = self.segments[k].prim.eval(s)
        return p, d1 * v, d1 * a + d2 * (v * v)

    def resting(self, t: float) -> bool:
        """Whether the tip rests at time t in a piece without motion (a dwell or a hold)."""
        if not self._pieces or t >= self.duration_s:
            return False
        p = self._pieces[self._piece_at(t)]
        return p.trajectory is None and not p.cruise and t >= p.t0

    def dwelling(self, t: float) -> bool:
        """Whether time t lies in a dwell (G4) of the program."""
        if not self._pieces or t >= self.duration_s:
            return False
        p = self._pieces[self._piece_at(t)]
        return (p.trajectory is None and not p.cruise and math.isfinite(p.duration)
                and p.t0 <= t)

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
        t = max(t, 0.0)
        i = self._piece_at(t)
        p = self._pieces[i]
        if p.trajectory is None and not p.cruise:
            if math.isinf(p.duration):  # resting in a hold
                if not self.held:
                    self._pieces[i] = Profile(p.t0, t - p.t0, p.primitive, p.s0, None)
                    self._replan(i + 1, t, p.primitive, p.s0, 0.0, 0.0)
                return
            # a dwell runs to its end; what follows is re-planned (or held) from there
            t_end = p.t0 + p.duration
            if self.held:
                del self._pieces[i + 1:]
                self._pieces.append(Profile(t_end, math.inf, p.primitive, p.s0, None))
                self._finish(math.inf)
            else:
                self._replan(i + 1, t_end, p.primitive, p.s0, 0.0, 0.0)
            return
        k, s, v, a = self.path_state(t)
        self._pieces[i] = dataclasses.replace(p, duration=t - p.t0)
        if self.held:
            self._stop(i + 1, t, k, s, v, a)
        else:
            self._replan(i + 1, t, k, s, v, a)

    def _stop(self, piece: int, t: float, k: int, s: float, v: float, a: float) -> None:
        """The quickest stop from (s, v, a) on segment k, then an open-ended rest; a stop
        that would run past the segment's end stops at the next junctions instead."""
        seg = self.segments[k]
        traj = stop_profile(Limits(max(self._speed_cap(k), v), seg.acc, seg.jerk), s, v, a)
        end = traj.position_extrema[0].max
        if end > seg.prim.length:
            self._replan(piece, t, k, s, v, a)
            return
        del self._pieces[piece:]
        t1 = t + float(traj.duration)
        self._pieces.append(Profile(t, float(traj.duration), k, 0.0, traj))
        self._pieces.append(Profile(t1, math.inf, k, end, None))
        self._finish(math.inf)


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
