"""The planner's first steps: canonical moves -> blended primitives with their bounds,
corner speeds, stops and rests.

:func:`build_segments` makes the :class:`SegmentPlan` that
:class:`~engraver_ros.nc.planner.PlannedPath` plans its junction speeds and profiles on
(steps 3 and 4, in :mod:`engraver_ros.nc.planner`):

1. geometry: every move becomes a primitive (a line or a helical arc, kept as an arc);
   under G64 a corner becomes a circular blend tangent to both curves, within the path
   tolerance P of the move before the corner, trimming at most half of either
   primitive (so neighbouring blends never overlap). Two lines: the closed form, the
   blend's middle at exactly P from both lines. A line and an arc, or two arcs, when
   they lie in one plane (no helix): the circle of radius rho tangent to both on the
   inside of the turn (its centre where the curves' offsets by rho meet), rho the
   largest (bisection) whose deviation from the programmed curves stays within
   0.999 P (measured along the blend, zoomed in on its largest value:
   :func:`~engraver_ros.nc.blend.blend_corner`). Other corners keep their point: G61,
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
   run, and the first block whose planned path leaves it is named (file:line)
   (:mod:`engraver_ros.nc.bounds`).

Then the layout of the junctions (junction j is before segment j, junction len: the
end): a dwell rests at its junction, which is a stop like the start, the end and the end
of every G61.1 block; a corner that keeps its point caps the speed at its junction.

Corner speed of a kept corner: the velocity's direction jumps there by 2 v sin(phi/2).
The jump plus what the acceleration next to the corner adds in one control period dt
(at most J dt tangentially, a junction being at rest in acceleration, and v^2 kappa
across) is at most A dt, so the sampled velocity never changes between two samples by
more than the acceleration limit allows anywhere else; the rods' rate jumps by at most
their acceleration limit (the same share) times dt.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from collections.abc import Set as AbstractSet
from dataclasses import dataclass

import numpy as np

from ..core.kinematics import Kinematics
from ..core.params import MachineParams
from ..core.validate import FloatArray
from .blend import blend_corner, corner_fillet
from .bounds import (
    FD_STEP_M,
    ROD_MARGIN,
    IntArray,
    Tips,
    joint_derivatives,
    sample_kinds,
    speed_bounds,
)
from .geometry import Arc, Line, Primitive, Still
from .joints import OUTSIDE_GANTRY, JointModel
from .moves import VERTICAL, ArcFeed, Dwell, Program, Source, StraightFeed, Traverse, Vec2
from .profile import PlanError
from .vectors import Vec3

__all__ = ['Segment', 'SegmentPlan', 'build_segments', 'where']

class Segment:
    """A primitive with its bounds: what the junction passes and the profiles need.

    The bounds are of the path parameter (arc length along the primitive): ``hard`` its
    speed, ``acc`` its acceleration, ``jerk`` its jerk, each the largest that keeps the
    tip within the path limits and every rod within its limits (with ROD_MARGIN).
    """

    __slots__ = ('acc', 'dtilt', 'feed', 'hard', 'jerk', 'length', 'move', 'prim', 'tilt0',
                 'tilt1')

    def __init__(self, prim: Primitive, move: int, feed: float, hard: float, acc: float,
                 jerk: float, tilt0: Vec2 = VERTICAL, dtilt: Vec2 = VERTICAL,
                 tilt1: Vec2 | None = None) -> None:
        self.prim = prim
        """The line, arc or corner blend."""
        self.move = move
        """Index of its move in the program's moves (a blend: the move before it)."""
        self.feed = feed
        """The programmed speed cap [m/s] (inf for a rapid: only the hard limits apply)."""
        self.hard = hard
        """The speed cap of the limits [m/s]."""
        self.acc = acc
        """The acceleration bound [m/s^2]."""
        self.jerk = jerk
        """The jerk bound [m/s^3]."""
        self.length = prim.length
        """The primitive's length [m] (a pure rotary move's: its tilt-space length [rad])."""
        self.tilt0 = tilt0
        """The tool's tilts (alpha, beta) at s = 0 [rad]."""
        self.dtilt = dtilt
        """Their derivative along s [rad/m] (a pure rotary move: [-]): the tilts are
        tilt0 + s dtilt, linear within the move."""
        self.tilt1 = tilt0 if tilt1 is None else tilt1
        """The tilts at the end (exactly the program's) [rad]."""

    def tilt_at(self, s: float) -> Vec2:
        """The tilts (alpha, beta) at ``s`` [rad]: tilt0 + s dtilt, exactly tilt1 at the
        end."""
        if s >= self.length:
            return self.tilt1
        t, d = self.tilt0, self.dtilt
        return (t[0] + s * d[0], t[1] + s * d[1])

    def __repr__(self) -> str:
        return (f'Segment(move={self.move}, feed={self.feed!r}, hard={self.hard!r}, '
                f'acc={self.acc!r}, jerk={self.jerk!r}, prim={self.prim!r})')


@dataclass(frozen=True)
class SegmentPlan:
    """The segments of a program and its junctions (junction j is before segment j,
    junction ``len(segments)`` is the end); read-only for the planner."""

    segments: list[Segment]
    """The primitives in order, with their bounds."""
    rests: Mapping[int, float]
    """Junction -> dwell there [s] (the dwells of the program, summed per junction)."""
    stops: AbstractSet[int]
    """Junctions the motion stops at: the start, the end, dwells, G61.1 block ends."""
    corner_caps: Mapping[int, float]
    """Junction -> speed cap [m/s] of a corner that keeps its point."""
    lengths: FloatArray
    """Per segment: length [m], ..."""
    acc: FloatArray
    """... acceleration bound [m/s^2], ..."""
    jerk: FloatArray
    """... jerk bound [m/s^3], ..."""
    hard: FloatArray
    """... speed cap of the limits [m/s] ..."""
    feed: FloatArray
    """... and programmed feed [m/s] (inf: a rapid), as arrays (empty without motion)."""


# prim, move, feed, mode, tolerance, tilts at start and end
_Raw = tuple[Primitive | None, int, float, str, float, Vec2, Vec2]
# prim, move, feed, mode, tangent in, tilts at start and end
_Prim = tuple[Primitive | None, int, float, str, bool, Vec2, Vec2]
_Motion = tuple[Primitive, int, float, Vec2, Vec2]  # prim, move, feed, tilts


def build_segments(program: Program, machine: MachineParams, period_s: float = 1e-3,
                   kin: Kinematics | None = None, mode: str = 'head_only') -> SegmentPlan:
    """Steps 1 and 2 of the planner for ``program`` on ``machine``: the blended
    primitives with their bounds, checked against the workspace, and the junctions'
    stops, rests and corner caps (the corner speed depends on the control period
    ``period_s`` [s]). ``kin``: the head's kinematics (made here when None). ``mode``:
    'head_only' (the rods bound the motion, the gantry at home) or 'tcp' (the gantry axes
    and the rods, the tool's tilts as programmed).

    Raises:
        PlanError: a move does not start where the one before ended, the path leaves
            the workspace (named with its file and line; in tcp: the gantry's travel or
            the head's workspace), or a head_only plan of a program that tilts the tool.
    """
    model = JointModel(machine, mode, kin)
    if not model.tcp:
        _refuse_tilts(program)
    start = program.start_m
    raw = _raw_moves(program, (float(start[0]), float(start[1]), float(start[2])),
                     program.start_tilt_rad)
    prims = _blend(raw)
    motion = [(p, mv, f, t0, t1) for p, mv, f, _, _, t0, t1 in prims if p is not None]
    segs: list[Segment] = []
    empty = np.zeros(0)
    arrays: tuple[FloatArray, ...] = (empty, empty, empty, empty, empty)
    if motion:
        segs, arrays = _bound(motion, program, machine, model)
    rests, stops, corner_caps = _layout(prims, segs, machine, model, float(period_s))
    lengths, acc, jerk, hard, feed = arrays
    return SegmentPlan(segs, rests, stops, corner_caps, lengths, acc, jerk, hard, feed)


def where(source: Source) -> str:
    """``file:line`` of a move, for messages."""
    return f'{source.file}:{source.line}'


def _refuse_tilts(program: Program) -> None:
    """head_only: the tip fixes the head's tilts, a program cannot set them."""
    for move in program.moves:
        if isinstance(move, (Traverse, StraightFeed, ArcFeed)) and (
                move.start_tilt_rad != VERTICAL or move.end_tilt_rad != VERTICAL):
            raise PlanError(f'{where(move.source)}: the move tilts the tool (A/B), which '
                            'head_only kinematics cannot do (the tip fixes the head\'s '
                            'tilts): plan it in tcp')


def _raw_moves(program: Program, start: Vec3, start_tilt: Vec2 = VERTICAL) -> list[_Raw]:
    """The motion moves as primitives (dwells as None) with their feed, path mode and
    blend tolerance; a move that does not start where the one before ended is an error.

    A pure rotary move (the tip still, the tilts changing) is a :class:`Still` whose
    length is its tilt-space distance [rad] and whose feed is in rad/s."""
    moves = program.moves
    raw: list[_Raw] = []
    position = start
    tilt = start_tilt
    for index, move in enumerate(moves):
        if isinstance(move, Dwell):
            raw.append((None, index, move.duration_s, 'dwell', 0.0, tilt, tilt))
            continue
        if not isinstance(move, (Traverse, StraightFeed, ArcFeed)):
            continue
        begin = move.start_m
        if begin != position and math.dist(begin, position) > 1e-9:
            raise PlanError(f'{where(move.source)}: move starts at {list(begin)} m, '
                            f'not where the previous one ended ({list(position)} m)')
        t0, t1 = move.start_tilt_rad, move.end_tilt_rad
        if t0 != tilt and math.dist(t0, tilt) > 1e-12:
            raise PlanError(f'{where(move.source)}: move starts at tilts {list(t0)} rad, '
                            f'not where the previous one ended ({list(tilt)} rad)')
        prim: Primitive | None
        if isinstance(move, ArcFeed):
            prim = Arc.make(begin, move.end_m, move.center_m, move.normal,
                            move.angle_rad, index)
        else:
            prim = Line.between(begin, move.end_m, index)
            if prim is None and t1 != t0:
                prim = Still(math.hypot(t1[0] - t0[0], t1[1] - t0[1]), index,
                             (float(begin[0]), float(begin[1]), float(begin[2])))
        position = move.end_m
        tilt = t1
        if prim is None:
            continue
        if isinstance(move, Traverse):
            feed = math.inf
        elif move.duration_s is not None:
            feed = prim.length / move.duration_s
        elif isinstance(move, StraightFeed) and move.feed_rad_s is not None:
            feed = move.feed_rad_s
        else:
            assert move.feed_m_s is not None
            feed = move.feed_m_s
        path = move.path
        tol = path.tolerance_m if path.mode == 'G64' else 0.0
        raw.append((prim, index, feed, path.mode, tol, t0, t1))
    return raw


def _blend(raw: list[_Raw]) -> list[_Prim]:
    """Trim corners under G64 into blends; the primitives in order, dwells as None,
    each with whether it starts tangent to the one before by construction."""
    trims = [[0.0, 0.0] for _ in raw]  # (start, end) trim of each primitive [m]
    blends: dict[int, Arc] = {}
    for i in range(len(raw) - 1):
        pa, move, _, mode, tol, ta0, ta1 = raw[i]
        pb, tb0, tb1 = raw[i + 1][0], raw[i + 1][5], raw[i + 1][6]
        if pa is None or pb is None or mode != 'G64' or tol <= 0.0:
            continue
        if ta0 != ta1 or tb0 != tb1:  # the tilts change across the corner: keep its point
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
    for i, (prim, move, feed, mode, _tol, tilt0, tilt1) in enumerate(raw):
        if prim is None:
            out.append((None, move, feed, 'dwell', False, tilt0, tilt1))
            after_blend = False
            continue
        t0, t1 = trims[i]
        if t0 or t1:  # only moves of constant tilts are trimmed
            part = prim.sub(t0, prim.length - t1)
            if part is not None and part.length > 1e-7:
                out.append((part, move, feed, mode, after_blend, tilt0, tilt1))
                after_blend = False
        else:
            out.append((prim, move, feed, mode, after_blend, tilt0, tilt1))
            after_blend = False
        if i in blends:
            out.append((blends[i], move, min(feed, raw[i + 1][2]), 'blend', True, tilt1,
                        tilt1))
            after_blend = True
    return out


def _bound(motion: list[_Motion], program: Program, machine: MachineParams,
           model: JointModel) -> tuple[list[Segment], tuple[FloatArray, ...]]:
    """Each primitive's speed, acceleration and jerk bounds, as segments and as arrays
    (lengths, acc, jerk, hard, feed); the workspace check."""
    m = machine
    prims = [p for p, _, _, _, _ in motion]
    kinds = sample_kinds(prims)
    speed = kinds.speed
    length_arr = np.array([p.length for p, _, _, _, _ in motion])
    # the tilts: tilt0 + s dtilt along each primitive
    tilt0 = np.array([t0 for _, _, _, t0, _ in motion], dtype=float)
    tilt1 = np.array([t1 for _, _, _, _, t1 in motion], dtype=float)
    dtilt = (tilt1 - tilt0) / length_arr[:, None]
    dtilt[np.all(tilt1 == tilt0, axis=1)] = 0.0
    g1, g2, first_bad, tips = joint_derivatives(model, prims, kinds, length_arr, tilt0,
                                                dtilt)
    _refuse_outside(motion, program, model, first_bad, tips)
    feed = np.array([f for _, _, f, _, _ in motion])
    hard, acc = speed_bounds(m, model, speed, kinds.curv, g1, g2, feed)
    if model.tcp:
        # the joints' jerk (its first-order term |q'| jerk) within the path's jerk limit
        # too; a pure rotary move has no tip speed to bound it otherwise
        jerk = m.path_jerk_max_m_s3 / np.maximum(speed, np.max(g1, axis=1))
    else:
        jerk = m.path_jerk_max_m_s3 / speed
    segs = [Segment(prim, mv, f, h, a, j, t0, (float(d[0]), float(d[1])), t1)
            for (prim, mv, f, t0, t1), h, a, j, d
            in zip(motion, hard.tolist(), acc.tolist(), jerk.tolist(), dtilt, strict=True)]
    return segs, (length_arr, acc, jerk, hard, feed)


def _refuse_outside(motion: list[_Motion], program: Program, model: JointModel,
                    first_bad: IntArray, tips: Tips) -> None:
    """The first primitive with a sample outside the workspace is an error at its move."""
    bad = np.flatnonzero(first_bad >= 0)
    if len(bad):
        k = int(bad[0])
        move = program.moves[motion[k][1]]
        tip, tilt, code = tips[k]
        where_tip = [round(float(x), 6) for x in tip]
        if not model.tcp:
            raise PlanError(f'{where(move.source)}: the path leaves the workspace at '
                            f'{where_tip} m in base_link ({model.why(tip, None)})')
        assert tilt is not None
        what = 'gantry travel' if code == OUTSIDE_GANTRY else 'head workspace'
        raise PlanError(f'{where(move.source)}: the path leaves the {what} (tcp) at tip '
                        f'{where_tip} m in world, tilts A {math.degrees(tilt[0]):.6g} deg, '
                        f'B {math.degrees(tilt[1]):.6g} deg ({model.why(tip, tilt)})')


def _layout(prims: list[_Prim], segs: list[Segment], machine: MachineParams,
            model: JointModel, period_s: float
            ) -> tuple[dict[int, float], set[int], dict[int, float]]:
    """The junctions (junction j is before segment j, j = len: the end): their rests
    (dwells) [s], their stops and the speed caps [m/s] of the corners that keep their
    point. A pure rotary move starts and ends at rest (its parameter is an angle, its
    neighbours' a length); a junction where the tilts' rate along the path changes
    (tcp) is a corner for the joints."""
    rests: dict[int, float] = {}
    stops: set[int] = set()
    corner_caps: dict[int, float] = {}
    k = 0
    prev_mode = ''
    prev_prim: Primitive | None = None
    for prim, _move, feed, mode, smooth, _t0, _t1 in prims:
        if prim is None:
            rests[k] = rests.get(k, 0.0) + feed
            stops.add(k)
            prev_prim = None
            continue
        if prev_mode == 'G61.1' or type(prim) is Still or type(prev_prim) is Still:
            stops.add(k)
        elif prev_prim is not None and not smooth:
            t_in, t_out = prev_prim.tangent_end(), prim.tangent_start()
            c = t_in[0] * t_out[0] + t_in[1] * t_out[1] + t_in[2] * t_out[2]
            phi = math.acos(max(-1.0, c)) if c < 1.0 - 1e-15 else 0.0
            if phi > 1e-9 or segs[k - 1].dtilt != segs[k].dtilt:
                corner_caps[k] = _corner_speed(machine, model, period_s, segs[k - 1],
                                               segs[k], phi)
        prev_prim, prev_mode = prim, mode
        k += 1
    stops.add(0)
    stops.add(len(segs))
    return rests, stops, corner_caps


def _corner_speed(machine: MachineParams, model: JointModel, dt: float, a: Segment,
                  b: Segment, phi: float) -> float:
    """Speed [m/s] at a corner that keeps its point.

    The velocity's direction jumps there, by 2 v sin(phi / 2). Within one control
    period dt that jump and the acceleration next to the corner (at most J dt
    tangentially, a junction being at rest in acceleration, plus v^2 kappa across)
    change the velocity by at most A dt: the velocity then changes between two
    samples no more than the acceleration limit allows anywhere else. The joints' rate
    jumps too (the rods; in tcp the gantry axes, with the jump of the tilts' rate): by
    at most their acceleration limit (with the same share) times dt.
    """
    m = machine
    acc = m.path_acceleration_max_m_s2
    share = max(1.0 - m.path_jerk_max_m_s3 * dt / acc, 0.0)
    cap = math.inf
    if phi > 1e-9:
        chord = 2.0 * math.sin(0.5 * phi)
        cap = share * acc * dt / chord
        kappa = max(a.prim.curvature_max, b.prim.curvature_max)
        cap = max(share * acc - cap * cap * kappa, 0.0) * dt / chord
    tip = np.array(a.prim.end)
    # the joints' rate per unit tip speed on each side of the corner
    d_in = np.array(a.prim.at(a.prim.length)[1])
    d_out = np.array(b.prim.at(0.0)[1])
    h = FD_STEP_M
    tl = None
    if model.tcp:
        t_mid = np.array(b.tilt0)
        tl = np.array([t_mid - h * np.array(a.dtilt), t_mid, t_mid + h * np.array(b.dtilt)])
    q = model.joints(np.array([tip - h * d_in, tip, tip + h * d_out]), tl)[0]
    jump = np.abs((q[2] - q[1]) - (q[1] - q[0])) / h
    if np.any(jump > 0):
        cap = min(cap, float(np.min(model.acceleration_max * ROD_MARGIN * share
                                    * dt / np.maximum(jump, 1e-300))))
    return cap


