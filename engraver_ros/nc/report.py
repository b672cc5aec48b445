"""What a planned program asks of the machine: peaks against the limits, deviation, figure.

``engraver plan`` prints :func:`format_report` of :func:`plan_report` and draws
:func:`plot_plan`. :func:`path_distance` (the distance of points from the programmed path)
is also what a bag's contour error is measured with.

Pure numpy (matplotlib only inside :func:`plot_plan`); no ROS.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.kinematics import Kinematics
from ..core.params import MachineParams
from ..core.validate import FloatArray
from .geometry import Arc, Line, Primitive
from .moves import ArcFeed, Dwell, Program, SpindleChange, StraightFeed, ToolChange, Traverse
from .run import ProgramRun

__all__ = [
    'PlanResult',
    'PlanSamples',
    'format_report',
    'path_distance',
    'plan_report',
    'plot_plan',
    'programmed_path',
    'rod_motion_of_tips',
    'run_plan',
    'sample_plan',
]

#: An arc whose rise and drift are both below this [m] is a plane circle (closed form).
PLANAR_EPS_M = 1.0e-12
#: An arc whose in-plane drift over its angle exceeds this share of its radius (never one
#: of the interpreter's: its arcs drift by at most 0.028 mm) is also searched in windows
#: of FALLBACK_WINDOW_RAD.
LARGE_DRIFT = 1.0e-3
FALLBACK_WINDOW_RAD = 0.05
#: A planned segment whose middle is further than this from the programmed path [m] is a
#: corner blend.
BLEND_OFF_PATH_M = 1.0e-9
#: Iterations of the safeguarded Newton solve on a helix's angle (it stops sooner).
_NEWTON_ITERATIONS = 60


# -- the programmed path ------------------------------------------------------------------

def programmed_path(program: Program) -> list[Primitive]:
    """The unblended programmed geometry: a line per G0/G1, an arc per G2/G3 [m, base_link].

    Moves of zero length give no primitive; each primitive's ``move`` is the index of its
    move in ``program.moves``.
    """
    out: list[Primitive] = []
    for index, move in enumerate(program.moves):
        if isinstance(move, ArcFeed):
            out.append(Arc.make(move.start_m, move.end_m, move.center_m, move.normal,
                                move.angle_rad, index))
        elif isinstance(move, (Traverse, StraightFeed)):
            line = Line.between(move.start_m, move.end_m, index)
            if line is not None:
                out.append(line)
    return out


# -- distance to the path -----------------------------------------------------------------

@dataclass
class _Geometry:
    """The primitives as arrays: lines and arcs, indexed by the primitive's position."""

    count: int
    kind: np.ndarray  # (P,) 0 line, 1 plane arc, 2 helix (or drifting arc)
    length: FloatArray
    speed: FloatArray  # |p'| bound
    # lines
    start: FloatArray
    direction: FloatArray
    # arcs: p(phi) = c + r (cos phi e1 + sin phi e2) + phi w, 0 <= phi <= angle
    center: FloatArray
    e1: FloatArray
    e2: FloatArray
    normal: FloatArray
    radius: FloatArray
    angle: FloatArray
    w: FloatArray

    @staticmethod
    def of(primitives: Sequence[Primitive]) -> _Geometry:
        n = len(primitives)
        z3 = np.zeros((n, 3))
        g = _Geometry(n, np.zeros(n, dtype=np.int64), np.zeros(n), np.ones(n), z3.copy(),
                      z3.copy(), z3.copy(), z3.copy(), z3.copy(), z3.copy(), np.zeros(n),
                      np.zeros(n), z3.copy())
        for i, prim in enumerate(primitives):
            g.length[i] = prim.length
            if isinstance(prim, Line):
                g.start[i], g.direction[i] = prim.start_m, prim.direction
            elif isinstance(prim, Arc):
                g.center[i], g.e1[i], g.e2[i] = prim.center, prim.e1, prim.e2
                g.normal[i], g.radius[i], g.angle[i] = prim.normal, prim.radius, prim.angle
                drift = np.array(prim.drift)
                g.w[i] = (prim.rise * np.array(prim.normal) + drift) / prim.angle
                flat = abs(prim.rise) <= PLANAR_EPS_M and float(np.abs(drift).max()) \
                    <= PLANAR_EPS_M
                g.kind[i] = 1 if flat else 2
                g.speed[i] = prim.speed_max
            else:
                raise TypeError(f'path_distance: not a line or an arc: {prim!r}')
        return g

    def points_at(self, index: np.ndarray, s: FloatArray) -> FloatArray:
        """p(s) of primitive ``index[j]`` at arc-length parameter ``s[j]`` (as eval_many)."""
        out = self.start[index] + s[:, None] * self.direction[index]
        arc = self.kind[index] > 0
        if np.any(arc):
            k = index[arc]
            phi = self.angle[k] * s[arc] / self.length[k]
            out[arc] = (self.center[k] + self.radius[k, None]
                        * (np.cos(phi)[:, None] * self.e1[k] + np.sin(phi)[:, None] * self.e2[k])
                        + phi[:, None] * self.w[k])
        return out  # type: ignore[no-any-return]


def _pieces(g: _Geometry, step: float) -> tuple[FloatArray, FloatArray, np.ndarray]:
    """Split every primitive into pieces of at most ``step`` [m]: their midpoints (on the
    path), radii (every point of a piece is within it of the midpoint) and primitives."""
    counts = np.maximum(np.ceil(g.length / step), 1.0).astype(np.int64)
    owner = np.repeat(np.arange(g.count), counts)
    first = np.concatenate(([0], np.cumsum(counts)[:-1]))
    j = np.arange(owner.size) - np.repeat(first, counts)
    piece = g.length[owner] / counts[owner]
    mid = g.points_at(owner, (j + 0.5) * piece)
    radius = 0.5 * piece * g.speed[owner] * (1.0 + 1e-9) + 1e-15
    return mid, radius, owner


def _line_distance(g: _Geometry, prim: np.ndarray, x: FloatArray) -> FloatArray:
    a, u = g.start[prim], g.direction[prim]
    t = np.clip(np.einsum('ij,ij->i', x - a, u), 0.0, g.length[prim])
    return np.linalg.norm(x - a - t[:, None] * u, axis=1)  # type: ignore[no-any-return]


def _arc_local(g: _Geometry, prim: np.ndarray, x: FloatArray
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
    d = x - g.center[prim]
    return (np.einsum('ij,ij->i', d, g.e1[prim]), np.einsum('ij,ij->i', d, g.e2[prim]),
            np.einsum('ij,ij->i', d, g.normal[prim]))


def _plane_arc_distance(g: _Geometry, prim: np.ndarray, x: FloatArray) -> FloatArray:
    """Closed form: the angle of the point's projection, clamped to the arc's extent."""
    d1, d2, dn = _arc_local(g, prim, x)
    r, ang = g.radius[prim], g.angle[prim]
    rho = np.hypot(d1, d2)
    theta = np.mod(np.arctan2(d2, d1), 2.0 * math.pi)
    inside = (theta <= ang) | (ang >= 2.0 * math.pi)
    out = np.hypot(dn, rho - r)
    if not np.all(inside):
        o = ~inside
        ends = []
        for phi in (np.zeros(int(o.sum())), ang[o]):
            ends.append(np.sqrt((r[o] * np.cos(phi) - d1[o]) ** 2
                                + (r[o] * np.sin(phi) - d2[o]) ** 2 + dn[o] ** 2))
        out[o] = np.minimum(ends[0], ends[1])
    return out  # type: ignore[no-any-return]


def _helix_distance(g: _Geometry, prim: np.ndarray, x: FloatArray) -> FloatArray:
    """A helix (or an arc with drift): the least of the ends and of one minimum per turn.

    In the arc's frame the squared distance is f(phi) = |q(phi)|^2 with q = r (cos phi,
    sin phi, 0) + phi w - d. For a pure helix (w along the normal, pitch h per radian)
    f'' = 2 (h^2 + r rho cos(phi - theta)): f is convex on the windows |phi - theta - 2 pi
    k| <= arccos(-h^2 / (r rho)) around each turn's angle of the point, and concave
    between them, so a minimum on [0, angle] is an end or the one stationary point of a
    window. Each window's is found by a safeguarded Newton iteration on f' (the exact f,
    drift included; the interpreter's drift is at most its arc-radius tolerance, and a
    larger one, see LARGE_DRIFT, is also searched in short windows).
    """
    d1, d2, dn = _arc_local(g, prim, x)
    r, ang = g.radius[prim], g.angle[prim]
    w = g.w[prim]
    w1 = np.einsum('ij,ij->i', w, g.e1[prim])
    w2 = np.einsum('ij,ij->i', w, g.e2[prim])
    w3 = np.einsum('ij,ij->i', w, g.normal[prim])
    rho = np.hypot(d1, d2)
    theta = np.mod(np.arctan2(d2, d1), 2.0 * math.pi)
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(r * rho > 0.0, -(w3 * w3) / (r * rho), -np.inf)
    half = np.arccos(np.clip(ratio, -1.0, 1.0))

    def dist(phi: FloatArray) -> FloatArray:
        q1 = r * np.cos(phi) + phi * w1 - d1
        q2 = r * np.sin(phi) + phi * w2 - d2
        q3 = phi * w3 - dn
        return np.sqrt(q1 * q1 + q2 * q2 + q3 * q3)  # type: ignore[no-any-return]

    best = np.minimum(dist(np.zeros_like(ang)), dist(ang))
    windows: list[tuple[FloatArray, FloatArray]] = []
    turns = int(np.ceil(float(ang.max()) / (2.0 * math.pi))) if ang.size else 0
    for k in range(-1, turns + 1):
        centre = theta + 2.0 * math.pi * k
        windows.append((np.maximum(centre - half, 0.0), np.minimum(centre + half, ang)))
    # a drift beyond what the interpreter makes: the turn windows are no longer exactly
    # where f is convex, so the angle is also searched in short windows
    wild = np.hypot(w1, w2) * ang > LARGE_DRIFT * r
    if np.any(wild):
        pieces = int(np.ceil(float(ang[wild].max()) / FALLBACK_WINDOW_RAD))
        for j in range(pieces):
            lo = np.where(wild, j * FALLBACK_WINDOW_RAD, np.inf)
            windows.append((lo, np.minimum(lo + FALLBACK_WINDOW_RAD, ang)))
    for lo, hi in windows:
        ok = lo < hi
        if not np.any(ok):
            continue
        idx = np.flatnonzero(ok)
        sel = (r[idx], ang[idx], w1[idx], w2[idx], w3[idx], d1[idx], d2[idx], dn[idx])
        phi = _window_minimum(lo[ok], hi[ok], sel)
        rr, _, ww1, ww2, ww3, dd1, dd2, ddn = sel
        q1 = rr * np.cos(phi) + phi * ww1 - dd1
        q2 = rr * np.sin(phi) + phi * ww2 - dd2
        q3 = phi * ww3 - ddn
        best[idx] = np.minimum(best[idx], np.sqrt(q1 * q1 + q2 * q2 + q3 * q3))
    return best


def _window_minimum(lo: FloatArray, hi: FloatArray, sel: tuple[FloatArray, ...]
                    ) -> FloatArray:
    """The minimiser of f on [lo, hi] where f' increases: an end, or the root of f'."""
    r, _, w1, w2, w3, d1, d2, dn = sel

    def slope(phi: FloatArray, m: np.ndarray) -> tuple[FloatArray, FloatArray]:
        c, s = np.cos(phi), np.sin(phi)
        q1 = r[m] * c + phi * w1[m] - d1[m]
        q2 = r[m] * s + phi * w2[m] - d2[m]
        q3 = phi * w3[m] - dn[m]
        t1, t2 = -r[m] * s + w1[m], r[m] * c + w2[m]
        return (q1 * t1 + q2 * t2 + q3 * w3[m],
                t1 * t1 + t2 * t2 + w3[m] * w3[m] - r[m] * (q1 * c + q2 * s))

    every = np.arange(lo.size)
    g_lo, _ = slope(lo, every)
    g_hi, _ = slope(hi, every)
    phi = np.where(g_lo >= 0.0, lo, hi)
    todo = np.flatnonzero((g_lo < 0.0) & (g_hi > 0.0))
    if todo.size == 0:
        return phi
    a, b = lo[todo].copy(), hi[todo].copy()
    x = 0.5 * (a + b)
    for _ in range(_NEWTON_ITERATIONS):
        gv, gd = slope(x, todo)
        neg = gv < 0.0
        a = np.where(neg, x, a)
        b = np.where(neg, b, x)
        with np.errstate(divide='ignore', invalid='ignore'):
            step = x - gv / gd
        bad = ~((step > a) & (step < b)) | ~(gd > 0.0)
        new = np.where(bad, 0.5 * (a + b), step)
        moved = np.abs(new - x)
        x = new
        if float(moved.max()) <= 1e-15 * max(1.0, float(np.abs(x).max())) \
                or float((b - a).max()) <= 1e-15:
            break
    phi[todo] = x
    return phi


def _exact(g: _Geometry, prim: np.ndarray, x: FloatArray) -> FloatArray:
    out = np.empty(prim.size)
    kind = g.kind[prim]
    for k, fn in ((0, _line_distance), (1, _plane_arc_distance), (2, _helix_distance)):
        m = kind == k
        if np.any(m):
            out[m] = fn(g, prim[m], x[m])
    return out


def _ragged(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenated ranges [starts[i], starts[i] + counts[i])."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.cumsum(counts) - counts
    return np.repeat(starts - offsets, counts) + np.arange(total)


_NEIGHBOURS = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)],
                       dtype=np.int64)


def path_distance(points: Any, primitives: Sequence[Primitive]) -> FloatArray:
    """Distance [m] from each point to the nearest point of the path ``primitives``.

    Exact for lines (clamped projection), plane arcs (the projection's angle, clamped to
    the arc) and helices (see :func:`_helix_distance`). The primitives are cut into pieces
    hashed in a grid; a point's candidates are the primitives of the pieces that may hold
    a nearer point than the nearest piece midpoint found, so each point is measured
    against a few primitives. Points far from the path are settled on coarser grids.

    Args:
        points: (N, 3) positions [m].
        primitives: lines and arcs (:mod:`engraver_ros.nc.geometry`), e.g.
            :func:`programmed_path`.

    Returns:
        (N,) distances [m] (inf for every point when there is no primitive).
    """
    x = np.asarray(points, dtype=float).reshape(-1, 3)
    out = np.full(len(x), math.inf)
    if not len(x) or not primitives:
        return out
    if not np.all(np.isfinite(x)):
        raise ValueError('path_distance: points must be finite')
    g = _Geometry.of(primitives)
    total = float(g.length.sum())
    step = max(total / (4.0 * g.count + 1024.0), 1e-7)
    todo = np.arange(len(x))
    while todo.size:
        mid, radius, owner = _pieces(g, step)
        cell = 2.0 * step
        lo = mid.min(axis=0)
        extent = np.ceil((mid.max(axis=0) - lo) / cell).astype(np.int64) + 1
        if float(np.prod(extent.astype(float) + 4.0)) > 4e18:  # keys must fit in int64
            step *= 2.0
            continue
        dims = extent + 4
        mc = np.floor((mid - lo) / cell).astype(np.int64) + 2
        keys = (mc[:, 0] * dims[1] + mc[:, 1]) * dims[2] + mc[:, 2]
        order = np.argsort(keys, kind='stable')
        ukeys, ustart, ucount = np.unique(keys[order], return_index=True, return_counts=True)
        xp = x[todo]
        pc = np.floor(np.clip((xp - lo) / cell, -1.0, extent.astype(float))).astype(np.int64) + 2
        nb = (pc[:, None, :] + _NEIGHBOURS[None, :, :]).reshape(-1, 3)
        nkeys = (nb[:, 0] * dims[1] + nb[:, 1]) * dims[2] + nb[:, 2]
        pos = np.clip(np.searchsorted(ukeys, nkeys), 0, len(ukeys) - 1)
        hit = ukeys[pos] == nkeys
        counts = np.where(hit, ucount[pos], 0)
        pieces = order[_ragged(ustart[pos], counts)]
        per_point = counts.reshape(-1, 27).sum(axis=1)
        which = np.repeat(np.arange(todo.size), per_point)
        d = np.linalg.norm(xp[which] - mid[pieces], axis=1)
        upper = np.full(todo.size, math.inf)
        np.minimum.at(upper, which, d)
        done = upper <= cell - float(radius.max())
        keep = done[which] & (d - radius[pieces] <= upper[which])
        pair = np.unique(which[keep] * np.int64(g.count) + owner[pieces[keep]])
        pt, prim = pair // g.count, pair % g.count
        exact = _exact(g, prim, xp[pt])
        best = np.full(todo.size, math.inf)
        np.minimum.at(best, pt, exact)
        out[todo[done]] = best[done]
        todo = todo[~done]
        step *= 2.0
    return out


# -- sampling the plan --------------------------------------------------------------------

def rod_motion_of_tips(machine: MachineParams, tips: Any, velocities: Any,
                       accelerations: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rod lengths [m], rates [m/s] and accelerations [m/s^2], (N, 3) each, of tip motions.

    :meth:`Kinematics.rod_motion_from_tip` on arrays, by the same closed forms differentiated
    in time: the axis n = -tip / |tip| and zp = |tip| - Ld, the platform's frame e2 =
    (0, n_z, -n_y) / |.|, e1 = e2 x n, the joint points e1 px + e2 py - zp n, and
    L'' = u . d'' + (|d'|^2 - L'^2) / L for each rod vector d. No workspace check.
    """
    t = np.asarray(tips, dtype=float).reshape(-1, 3)
    v = np.asarray(velocities, dtype=float).reshape(-1, 3)
    a = np.asarray(accelerations, dtype=float).reshape(-1, 3)

    def dot(p: FloatArray, q: FloatArray) -> FloatArray:
        return np.einsum('ij,ij->i', p, q)  # type: ignore[no-any-return]

    def unit(p: FloatArray, p1: FloatArray, p2: FloatArray
             ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """p / |p| and its first two time derivatives, with |p| and |p|'."""
        m = np.linalg.norm(p, axis=1)
        u = p / m[:, None]
        m1 = dot(u, p1)
        u1 = (p1 - u * m1[:, None]) / m[:, None]
        m2 = dot(u, p2) + m * dot(u1, u1)
        u2 = (p2 - u * m2[:, None] - 2.0 * u1 * m1[:, None]) / m[:, None]
        return u, u1, u2, m, m1

    s, s1, s2, r, r1 = unit(t, v, a)
    n, n1, n2 = -s, -s1, -s2
    z = r - machine.tool_length_m
    z1 = r1
    z2 = dot(s, a) + r * dot(s1, s1)

    def perp(p: FloatArray) -> FloatArray:
        return np.column_stack((np.zeros(len(p)), p[:, 2], -p[:, 1]))

    e2, e21, e22, _, _ = unit(perp(n), perp(n1), perp(n2))
    e1 = np.cross(e2, n)
    e11 = np.cross(e21, n) + np.cross(e2, n1)
    e12 = np.cross(e22, n) + 2.0 * np.cross(e21, n1) + np.cross(e2, n2)
    kin = Kinematics(machine)
    out = np.empty((3, len(t), 3))
    for i, (bx, by, px, py) in enumerate(kin.kernel.joints):
        d = px * e1 + py * e2 - z[:, None] * n - np.array([bx, by, 0.0])
        d1 = px * e11 + py * e21 - z1[:, None] * n - z[:, None] * n1
        d2 = (px * e12 + py * e22 - z2[:, None] * n - 2.0 * z1[:, None] * n1
              - z[:, None] * n2)
        length = np.linalg.norm(d, axis=1)
        u = d / length[:, None]
        rate = dot(u, d1)
        out[0, :, i] = length
        out[1, :, i] = rate
        out[2, :, i] = dot(u, d2) + (dot(d1, d1) - rate * rate) / length
    return out[0], out[1], out[2]


@dataclass
class PlanSamples:
    """The planned tip motion at the control period, with its rods and its deviation."""

    time_s: FloatArray
    position_m: FloatArray
    velocity_m_s: FloatArray
    acceleration_m_s2: FloatArray
    segment: np.ndarray
    """Index of the planner's segment at each sample (-1: before the first)."""
    line: np.ndarray
    """Program line at each sample (0 before the first move)."""
    feed_m_s: FloatArray
    """The programmed feed of the move at each sample, capped by the machine's speed
    limit (a rapid: the limit; a dwell or a stop: the move's feed still)."""
    rod_length_m: FloatArray
    rod_velocity_m_s: FloatArray
    rod_acceleration_m_s2: FloatArray
    deviation_m: FloatArray
    """Distance of each sample from the programmed path [m]."""
    programmed: list[Primitive] = field(default_factory=list)


def _move_feeds(program: Program, machine: MachineParams) -> dict[int, float]:
    feeds: dict[int, float] = {}
    vmax = machine.path_velocity_max_m_s
    for i, move in enumerate(program.moves):
        if isinstance(move, Traverse):
            feeds[i] = vmax
        elif isinstance(move, (StraightFeed, ArcFeed)):
            if move.feed_m_s is not None:
                feeds[i] = min(move.feed_m_s, vmax)
            else:
                assert move.duration_s is not None
                if isinstance(move, ArcFeed):
                    length = math.hypot(move.radius_m * move.angle_rad,
                                        float(np.dot(np.subtract(move.end_m, move.start_m),
                                                     move.normal)))
                else:
                    length = float(np.linalg.norm(np.subtract(move.end_m, move.start_m)))
                feeds[i] = min(length / move.duration_s, vmax) if move.duration_s > 0 else vmax
    return feeds


def sample_plan(run: ProgramRun, machine: MachineParams, rate_hz: float) -> PlanSamples:
    """Sample ``run``'s planned motion every 1 / ``rate_hz`` s from 0 to its end (the end
    included), as the trajectory generator does, with its rods and its deviation."""
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f'rate_hz must be a positive number, got {rate_hz!r}')
    path = run.path
    period = 1.0 / rate_hz
    duration = float(path.duration_s)
    if not math.isfinite(duration):
        raise ValueError('the planned motion has no end (held?)')
    count = math.floor(duration / period + 1e-9)
    times = np.arange(count + 1) * period
    if duration - times[-1] > 1e-12:
        times = np.append(times, duration)
    n = len(times)
    seg = np.empty(n, dtype=np.int64)
    s = np.empty(n)
    sv = np.empty(n)
    sa = np.empty(n)
    for i, t in enumerate(times.tolist()):
        seg[i], s[i], sv[i], sa[i] = path.path_state(t)
    pos = np.broadcast_to(np.array(run.program.start_m, dtype=float), (n, 3)).copy()
    vel = np.zeros((n, 3))
    acc = np.zeros((n, 3))
    for k in np.unique(seg).tolist():
        if k < 0:
            continue
        m = seg == k
        p, d1, d2 = path.segments[k].prim.eval_many(s[m])
        pos[m] = p
        vel[m] = d1 * sv[m, None]
        acc[m] = d1 * sa[m, None] + d2 * (sv[m] ** 2)[:, None]
    moves = np.array([sg.move for sg in path.segments] + [-1], dtype=np.int64)
    move_at = moves[seg]  # seg == -1 picks the trailing -1
    lines_of = np.array([mv.source.line for mv in run.program.moves] + [0], dtype=np.int64)
    feeds = _move_feeds(run.program, machine)
    feed_of = np.array([feeds.get(i, 0.0) for i in range(len(run.program.moves))] + [0.0])
    lengths, rates, accels = rod_motion_of_tips(machine, pos, vel, acc)
    programmed = programmed_path(run.program)
    deviation = path_distance(pos, programmed) if programmed else np.zeros(n)
    return PlanSamples(times, pos, vel, acc, seg, lines_of[move_at], feed_of[move_at],
                       lengths, rates, accels, deviation, programmed)


# -- the report ---------------------------------------------------------------------------

_KINDS = ((Traverse, 'traverse'), (StraightFeed, 'straight_feed'), (ArcFeed, 'arc_feed'),
          (Dwell, 'dwell'), (SpindleChange, 'spindle_change'), (ToolChange, 'tool_change'))


def _f(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def _peak(values: FloatArray, limit: float, samples: PlanSamples, unit: str
          ) -> dict[str, Any]:
    i = int(np.argmax(values))
    peak = float(values[i])
    return {f'peak_{unit}': peak, f'limit_{unit}': float(limit), 'ratio': peak / limit,
            'time_s': float(samples.time_s[i]), 'line': int(samples.line[i])}


def _segment_counts(run: ProgramRun, programmed: list[Primitive]) -> dict[str, int]:
    """The planner's segments: lines, arcs and corner blends. A blend is told by its
    middle, off the programmed path (the trimmed lines and arcs lie on it)."""
    segs = run.path.segments
    if not segs:
        return {'total': 0, 'lines': 0, 'arcs': 0, 'blends': 0}
    mids = np.array([sg.prim.eval(0.5 * sg.prim.length)[0] for sg in segs])
    off = path_distance(mids, programmed) > BLEND_OFF_PATH_M
    arc = np.array([isinstance(sg.prim, Arc) for sg in segs])
    return {'total': len(segs), 'lines': int(np.sum(~arc & ~off)),
            'arcs': int(np.sum(arc & ~off)), 'blends': int(np.sum(off))}


def plan_report(run: ProgramRun, machine: MachineParams, rate_hz: float,
                samples: PlanSamples | None = None) -> dict[str, Any]:
    """What the planned program asks of the machine, sampled at the control period.

    Args:
        run: the planned program (:func:`~engraver_ros.nc.run.load_program_run`).
        machine: the machine it was planned for (its limits).
        rate_hz: the control rate [Hz]: the samples' period.
        samples: :func:`sample_plan`'s, when already made (else they are made here).

    Returns:
        A JSON-ready dict in SI units (the key names say which): the program (file,
        sha256, blocks, moves), the plan (segments, duration, length), the path's and each
        rod's peaks against the limits (rod figures exact, by the IK's derivatives in
        time), the largest deviation from the programmed path and where, the path modes.
    """
    smp = samples if samples is not None else sample_plan(run, machine, rate_hz)
    prog, path = run.program, run.path
    moves = {name: sum(isinstance(m, cls) for m in prog.moves) for cls, name in _KINDS}
    moves['total'] = len(prog.moves)
    segments = _segment_counts(run, smp.programmed)
    lengths: dict[str, float] = {'traverse': 0.0, 'feed': 0.0}
    for prim in smp.programmed:
        rapid = isinstance(prog.moves[prim.move], Traverse)
        lengths['traverse' if rapid else 'feed'] += prim.length
    motion = [m for m in prog.moves if isinstance(m, (Traverse, StraightFeed, ArcFeed))]
    modes = sorted({m.path.mode for m in motion})
    tolerances = sorted({m.path.tolerance_m for m in motion if m.path.mode == 'G64'})
    feeds = [m.feed_m_s for m in motion if not isinstance(m, Traverse) and m.feed_m_s]
    speed = np.linalg.norm(smp.velocity_m_s, axis=1)
    accel = np.linalg.norm(smp.acceleration_m_s2, axis=1)
    rods: dict[str, Any] = {}
    for i in range(3):
        rods[f'rod{i + 1}'] = {
            'length_min_m': float(smp.rod_length_m[:, i].min()),
            'length_max_m': float(smp.rod_length_m[:, i].max()),
            'velocity': _peak(np.abs(smp.rod_velocity_m_s[:, i]),
                              machine.rod_velocity_max_m_s, smp, 'm_s'),
            'acceleration': _peak(np.abs(smp.rod_acceleration_m_s2[:, i]),
                                  machine.rod_acceleration_max_m_s2, smp, 'm_s2'),
        }
    path_v = _peak(speed, machine.path_velocity_max_m_s, smp, 'm_s')
    path_a = _peak(accel, machine.path_acceleration_max_m_s2, smp, 'm_s2')
    rod_v = max(r['velocity']['ratio'] for r in rods.values())
    rod_a = max(r['acceleration']['ratio'] for r in rods.values())
    j = int(np.argmax(smp.deviation_m))
    texts = {m.source.line: m.source.text for m in prog.moves}
    dev_line = int(smp.line[j])
    return {
        'program_file': prog.file,
        'program_sha256': prog.sha256,
        'work_offset_m': [float(x) for x in prog.work_offset_m],
        'start_m': [float(x) for x in prog.start_m],
        'rate_hz': float(rate_hz),
        'blocks': dict(prog.stats),
        'moves': moves,
        'segments': segments,
        'path_modes': modes,
        'g64_tolerance_m': max(tolerances) if tolerances else None,
        'g64_tolerances_m': tolerances,
        'feed_max_m_s': max(feeds) if feeds else None,
        'duration_s': float(path.duration_s),
        'samples': len(smp.time_s),
        'path_length_m': float(sum(sg.prim.length for sg in path.segments)),
        'programmed_length_m': lengths['traverse'] + lengths['feed'],
        'traverse_length_m': lengths['traverse'],
        'feed_length_m': lengths['feed'],
        'path_velocity': path_v,
        'path_acceleration': path_a,
        'rods': rods,
        'rod_velocity_ratio': rod_v,
        'rod_acceleration_ratio': rod_a,
        'limit_ratio_max': max(path_v['ratio'], path_a['ratio'], rod_v, rod_a),
        'deviation': {'max_m': _f(smp.deviation_m[j]), 'time_s': float(smp.time_s[j]),
                      'line': dev_line, 'text': texts.get(dev_line, ''),
                      'position_m': [float(x) for x in smp.position_m[j]]},
    }


def format_report(report: dict[str, Any]) -> str:
    """Aligned lines of :func:`plan_report` (mm, mm/s, m/s^2 as a machinist reads them)."""
    r = report
    off = ' '.join(f'{a} {x * 1e3:.3f}' for a, x in zip('XYZ', r['work_offset_m'], strict=True))
    b, mv, sg = r['blocks'], r['moves'], r['segments']
    tol = r['g64_tolerances_m']
    modes = ', '.join(r['path_modes']) or '-'
    if tol:
        modes += ' P' + ' / P'.join(f'{t * 1e3:g}' for t in tol) + ' mm'
    feed = '-' if r['feed_max_m_s'] is None else f'{r["feed_max_m_s"] * 6e4:.1f} mm/min'
    lines = [
        f'program    {r["program_file"]}',
        f'sha256     {r["program_sha256"]}',
        *([f'machine    {r["machine_file"]}'] if r.get('machine_file') else []),
        f'blocks     {b.get("blocks", 0)} ({b.get("motion_blocks", 0)} motion, '
        f'{b.get("comments", 0)} comment(s), {b.get("deleted_blocks", 0)} deleted, '
        f'{b.get("zero_length_moves", 0)} zero-length move(s)), {b.get("lines", 0)} lines',
        f'moves      {mv["total"]}: {mv["traverse"]} traverse, {mv["straight_feed"]} straight '
        f'feed, {mv["arc_feed"]} arc feed, {mv["dwell"]} dwell, {mv["tool_change"]} tool '
        f'change, {mv["spindle_change"]} spindle',
        f'segments   {sg["total"]}: {sg["lines"]} line(s), {sg["arcs"]} arc(s), '
        f'{sg["blends"]} corner blend(s)',
        f'work       G54 offset {off} mm (base_link); path mode {modes}; feed max {feed}',
        f'path       {r["path_length_m"] * 1e3:.3f} mm planned, '
        f'{r["programmed_length_m"] * 1e3:.3f} mm programmed ({r["feed_length_m"] * 1e3:.3f} '
        f'feed, {r["traverse_length_m"] * 1e3:.3f} traverse)',
        f'duration   {r["duration_s"]:.3f} s ({r["samples"]} samples at {r["rate_hz"]:g} Hz)',
        '',
        f'{"peak":<28}{"value":>10}{"limit":>10}{"ratio":>8}{"at [s]":>10}{"line":>7}',
    ]

    def row(name: str, p: dict[str, Any], unit: str, scale: float) -> str:
        return (f'  {name:<26}{p[f"peak_{unit}"] * scale:10.3f}'
                f'{p[f"limit_{unit}"] * scale:10.3f}{p["ratio"]:8.3f}{p["time_s"]:10.3f}'
                f'{p["line"]:7d}')

    lines.append(row('path velocity [mm/s]', r['path_velocity'], 'm_s', 1e3))
    lines.append(row('path acceleration [m/s^2]', r['path_acceleration'], 'm_s2', 1.0))
    for name, rod in r['rods'].items():
        lines.append(row(f'{name} velocity [mm/s]', rod['velocity'], 'm_s', 1e3))
    for name, rod in r['rods'].items():
        lines.append(row(f'{name} acceleration [m/s^2]', rod['acceleration'], 'm_s2', 1.0))
    strokes = ', '.join(f'{name} {rod["length_min_m"] * 1e3:.2f} .. '
                        f'{rod["length_max_m"] * 1e3:.2f}' for name, rod in r['rods'].items())
    lines.append(f'rod lengths [mm]: {strokes}')
    verdict = 'within' if r['limit_ratio_max'] <= 1.0 else 'BEYOND'
    lines.append(f'largest ratio to a limit: {r["limit_ratio_max"]:.3f} ({verdict} the limits)')
    d = r['deviation']
    where = f' at {d["time_s"]:.3f} s, line {d["line"]}' + (f' ({d["text"].strip()})'
                                                              if d['text'] else '')
    dev = '-' if d['max_m'] is None else f'{d["max_m"] * 1e3:.4f} mm'
    tol_txt = '' if r['g64_tolerance_m'] is None else \
        f' (G64 tolerance {r["g64_tolerance_m"] * 1e3:g} mm)'
    lines.append(f'deviation from the programmed path: max {dev}{where}{tol_txt}')
    return '\n'.join(lines)


# -- the figure ---------------------------------------------------------------------------

def plot_plan(run: ProgramRun, samples: PlanSamples, png_path: str | Path,
              machine: MachineParams | None = None) -> Path:
    """The programmed path (thin) and the planned one (coloured by speed) in the XY plane
    of program coordinates [mm], over a panel of speed against time with the feed limit.

    Args:
        run: the planned program.
        samples: :func:`sample_plan`'s.
        png_path: the PNG to write (its folder is made).
        machine: draws the machine's speed limit too.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    from ..plots import DPI, FIGSIZE_IN

    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 1, height_ratios=(3.0, 1.0))
    ax, axv = fig.add_subplot(grid[0]), fig.add_subplot(grid[1])
    off = np.array(run.program.work_offset_m, dtype=float)
    first = True
    for prim in samples.programmed:
        n = max(2, math.ceil(prim.length / 2e-4) + 1)
        if isinstance(prim, Arc):
            n = max(n, math.ceil(prim.angle / 0.02) + 1)
        p = (prim.eval_many(np.linspace(0.0, prim.length, n))[0] - off) * 1e3
        rapid = isinstance(run.program.moves[prim.move], Traverse)
        ax.plot(p[:, 0], p[:, 1], color='0.55', lw=0.6, ls=':' if rapid else '-',
                label='programmed' if first else None, zorder=1)
        first = False
    xy = (samples.position_m[:, :2] - off[:2]) * 1e3
    speed = np.linalg.norm(samples.velocity_m_s, axis=1) * 1e3
    if len(xy) > 1:
        seg = np.stack((xy[:-1], xy[1:]), axis=1)
        lc = LineCollection(list(seg), cmap='viridis', linewidths=1.4, zorder=2, label='planned')
        lc.set_array(0.5 * (speed[:-1] + speed[1:]))
        ax.add_collection(lc)
        fig.colorbar(lc, ax=ax, label='tip speed [mm/s]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.autoscale_view()
    ax.set_xlabel('X [mm] (program)')
    ax.set_ylabel('Y [mm] (program)')
    ax.set_title(f'{Path(run.program.file).name}: programmed and planned path '
                 f'({run.path.duration_s:.2f} s)')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best')
    axv.plot(samples.time_s, speed, color='tab:blue', lw=1.0, label='tip speed')
    axv.plot(samples.time_s, samples.feed_m_s * 1e3, color='tab:orange', lw=0.8,
             ls='--', label='feed (programmed, capped)')
    if machine is not None:
        axv.axhline(machine.path_velocity_max_m_s * 1e3, color='tab:red', lw=0.8, ls=':',
                    label='speed limit')
    axv.set_xlabel('time [s]')
    axv.set_ylabel('speed [mm/s]')
    axv.grid(True, alpha=0.3)
    axv.legend(loc='upper right', fontsize='small')
    target = Path(png_path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=DPI, format='png')
    return target


# -- `engraver plan` ----------------------------------------------------------------------

@dataclass
class PlanResult:
    """What :func:`run_plan` made: the report, its text and the files written."""

    report: dict[str, Any]
    text: str
    files: list[Path]


def run_plan(program: str, *, machine_file: str | None = None,
             work_offset_m: Sequence[float] | None = None, rate_hz: float = 1000.0,
             json_path: str | Path | None = None, png_path: str | Path | None = None
             ) -> PlanResult:
    """``engraver plan``: read, interpret and plan ``program``, report, write the files.

    Args:
        program: a path, or a name in config/programs.
        machine_file: a machine parameter file (default the config folder's machine.yaml).
        work_offset_m: G54 [m] (default :data:`~engraver_ros.nc.run.DEFAULT_WORK_OFFSET_M`).
        rate_hz: the control rate [Hz].
        json_path, png_path: where to write the report and the figure (None: not).

    Raises:
        FileNotFoundError: no such program or machine file; ConfigError: a bad machine
        file; ProgramError, PlanError: a bad program (named by file and line); OSError:
        a file cannot be written.
    """
    from ..core.params import load_machine_params
    from ..paths import config_file, program_file
    from .run import DEFAULT_WORK_OFFSET_M, load_program_run

    path = program_file(program)
    machine_path = config_file(machine_file or 'machine.yaml')
    machine = load_machine_params(machine_path)
    offset = DEFAULT_WORK_OFFSET_M if work_offset_m is None else tuple(work_offset_m)
    run = load_program_run({'file': str(path), 'work_offset_m': [float(x) for x in offset]},
                           machine, rate_hz)
    samples = sample_plan(run, machine, rate_hz)
    report = {**plan_report(run, machine, rate_hz, samples), 'machine_file': str(machine_path)}
    text = format_report(report)
    files: list[Path] = []
    if json_path:
        target = Path(json_path)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps(report, indent=2) + '\n', encoding='utf-8')
        files.append(target)
    if png_path:
        files.append(plot_plan(run, samples, png_path, machine))
    if files:
        text += '\n\nwrote ' + ', '.join(str(f) for f in files)
    return PlanResult(report, text, files)
