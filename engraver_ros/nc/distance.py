"""Distance of points from a programmed path: the path of a program, exact distances to it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validate import FloatArray
from .geometry import Arc, Line, Primitive
from .moves import ArcFeed, Program, StraightFeed, Traverse

__all__ = ['path_distance', 'programmed_path']

#: An arc whose rise and drift are both below this [m] is a plane circle (closed form).
PLANAR_EPS_M = 1.0e-12
#: An arc whose in-plane drift over its angle exceeds this share of its radius (never one
#: of the interpreter's: its arcs drift by at most 0.028 mm) is also searched in windows
#: of FALLBACK_WINDOW_RAD.
LARGE_DRIFT = 1.0e-3
FALLBACK_WINDOW_RAD = 0.05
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
