"""Path primitives of the planner: lines and (helical) arcs by arc length, and corner blends.

Scalar evaluation (:meth:`Primitive.at`) is plain float arithmetic on tuples: the planner
calls it once per control period and per primitive while it plans, where numpy's per-call
cost would dominate. :func:`eval_lines` and :func:`eval_arcs` evaluate many primitives at
many parameters at once (the planner's bounds and workspace check).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..core.validate import FloatArray

__all__ = ['Arc', 'Line', 'Primitive', 'Still', 'Vec3', 'blend_corner', 'corner_fillet',
           'deflection_rad', 'eval_arcs', 'eval_lines']

Vec3 = tuple[float, float, float]

#: Below this length [m] a primitive is dropped (it is a point).
MIN_LENGTH_M = 1.0e-9
#: Corners that turn less than this [rad] are not blended (the path nearly goes straight
#: on: a blend's centre would lie far away, its points lost to round-off); they pass at
#: the planner's corner speed.
MIN_BLEND_RAD = 1.0e-7
#: Samples along a candidate blend when its deviation from the programmed curves is
#: measured (blends that involve an arc), and the share of the tolerance it may use (the
#: rest covers the deviation between the samples).
_BLEND_SAMPLES = 24
_BLEND_SHARE = 0.999
#: Arcs and lines count as coplanar (an arc corner can be blended) within this [-].
_COPLANAR = 1.0e-9


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _scale(a: Vec3, k: float) -> Vec3:
    return (a[0] * k, a[1] * k, a[2] * k)


def _axpy(k: float, x: Vec3, y: Vec3) -> Vec3:
    """k x + y."""
    return (k * x[0] + y[0], k * x[1] + y[1], k * x[2] + y[2])


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(a: Vec3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _unit(a: Vec3) -> Vec3:
    n = _norm(a)
    return (a[0] / n, a[1] / n, a[2] / n)


def _vec(v: Sequence[float]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


class Primitive:
    """A curve p(s), 0 <= s <= length [m], with p'(s) and p''(s) exact derivatives.

    For lines and circles s is the arc length (|p'| = 1); an arc whose end radius differs
    from its start radius (within the interpreter's tolerance) spreads the difference
    linearly over its angle, so |p'| departs from 1 by at most that difference over the
    arc's length (``speed_max`` says by how much).
    """

    __slots__ = ('length', 'move')

    length: float
    move: int
    """Index of the canonical move this primitive belongs to."""

    def at(self, s: float) -> tuple[Vec3, Vec3, Vec3]:
        """Position [m], p'(s) [-] and p''(s) [1/m] at ``s``, as tuples."""
        raise NotImplementedError

    def point(self, s: float) -> Vec3:
        """p(s) [m]."""
        return self.at(s)[0]

    def eval(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`at` as arrays."""
        p, d1, d2 = self.at(s)
        return np.array(p), np.array(d1), np.array(d2)

    def eval_many(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`at` at each of the (N,) values ``s``: three (N, 3) arrays."""
        raise NotImplementedError

    @property
    def start(self) -> Vec3:
        """p(0) [m]."""
        return self.point(0.0)

    @property
    def end(self) -> Vec3:
        """p(length) [m]."""
        return self.point(self.length)

    def tangent(self, s: float) -> Vec3:
        """Unit tangent at ``s``."""
        return _unit(self.at(s)[1])

    def tangent_start(self) -> Vec3:
        """Unit tangent at the start."""
        return self.tangent(0.0)

    def tangent_end(self) -> Vec3:
        """Unit tangent at the end."""
        return self.tangent(self.length)

    @property
    def speed_max(self) -> float:
        """Largest |p'| over the primitive (1 for lines and circles)."""
        return 1.0

    @property
    def curvature_max(self) -> float:
        """Largest |p''| over the primitive [1/m]."""
        return 0.0

    def sub(self, s0: float, s1: float) -> Primitive | None:
        """The part from s0 to s1 (0 <= s0 < s1 <= length), or None when it is a point."""
        raise NotImplementedError


class Line(Primitive):
    """p(s) = start + s u."""

    __slots__ = ('direction', 'start_m')

    def __init__(self, length: float, move: int, start_m: Vec3, direction: Vec3) -> None:
        self.length = length
        self.move = move
        self.start_m = start_m
        self.direction = direction

    def __repr__(self) -> str:
        return (f'Line(length={self.length!r}, move={self.move}, start_m={self.start_m}, '
                f'direction={self.direction})')

    @staticmethod
    def between(a: Sequence[float], b: Sequence[float], move: int) -> Line | None:
        """The line from ``a`` to ``b`` [m], or None when they coincide."""
        a3, b3 = _vec(a), _vec(b)
        d = _sub(b3, a3)
        n = _norm(d)
        if n < MIN_LENGTH_M:
            return None
        return Line(n, move, a3, (d[0] / n, d[1] / n, d[2] / n))

    def at(self, s: float) -> tuple[Vec3, Vec3, Vec3]:
        a, u = self.start_m, self.direction
        return ((a[0] + s * u[0], a[1] + s * u[1], a[2] + s * u[2]), u, (0.0, 0.0, 0.0))

    def point(self, s: float) -> Vec3:
        a, u = self.start_m, self.direction
        return (a[0] + s * u[0], a[1] + s * u[1], a[2] + s * u[2])

    def tangent(self, s: float) -> Vec3:
        return self.direction

    def tangent_start(self) -> Vec3:
        return self.direction

    def tangent_end(self) -> Vec3:
        return self.direction

    def eval_many(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = np.asarray(s, dtype=float)
        return eval_lines(np.array([self.start_m]), np.array([self.direction]),
                          np.zeros(len(s), dtype=int), s)

    def sub(self, s0: float, s1: float) -> Line | None:
        if s1 - s0 < MIN_LENGTH_M:
            return None
        return Line(s1 - s0, self.move, self.point(s0), self.direction)


class Arc(Primitive):
    """A circular arc about ``center`` turning right-handed about ``normal``, with a rise.

    p(phi) = c + r (cos phi e1 + sin phi e2) + (phi / angle) (rise n + drift), with phi =
    angle s / length. ``drift`` (at most the interpreter's 0.028 mm) makes the arc end
    exactly where the program's end point is.
    """

    __slots__ = ('_k', '_lin', 'angle', 'center', 'drift', 'e1', 'e2', 'normal', 'radius',
                 'rise')

    def __init__(self, length: float, move: int, center: Vec3, e1: Vec3, e2: Vec3,
                 normal: Vec3, radius: float, angle: float, rise: float = 0.0,
                 drift: Vec3 = (0.0, 0.0, 0.0)) -> None:
        self.length = length
        self.move = move
        self.center = center
        self.e1 = e1
        self.e2 = e2
        self.normal = normal
        self.radius = radius
        self.angle = angle
        self.rise = rise
        self.drift = drift
        self._k = angle / length  # dphi/ds
        self._lin = _scale(_axpy(rise, normal, drift), 1.0 / length)

    def __repr__(self) -> str:
        return (f'Arc(length={self.length!r}, move={self.move}, center={self.center}, '
                f'e1={self.e1}, e2={self.e2}, normal={self.normal}, radius={self.radius!r}, '
                f'angle={self.angle!r}, rise={self.rise!r}, drift={self.drift})')

    @staticmethod
    def make(start: Sequence[float], end: Sequence[float], center: Sequence[float],
             normal: Sequence[float], angle: float, move: int) -> Arc:
        """The arc of a canonical arc move (start, end, centre in start's plane [m])."""
        s3, e3, c3 = _vec(start), _vec(end), _vec(center)
        n = _unit(_vec(normal))
        r_vec = _sub(s3, c3)
        r_vec = _axpy(-_dot(r_vec, n), n, r_vec)
        radius = _norm(r_vec)
        if radius < MIN_LENGTH_M:
            raise ValueError('arc radius is zero')
        e1 = _scale(r_vec, 1.0 / radius)
        e2 = _cross(n, e1)
        rise = _dot(_sub(e3, s3), n)
        c_plane = _axpy(_dot(_sub(s3, c3), n), n, c3)
        ca, sa = math.cos(angle), math.sin(angle)
        nominal_end = _add(_add(c_plane, _scale(_axpy(ca, e1, _scale(e2, sa)), radius)),
                           _scale(n, rise))
        drift = _sub(e3, nominal_end)
        length = math.hypot(radius * angle, rise)
        return Arc(length, move, c_plane, e1, e2, n, radius, float(angle), rise, drift)

    def at(self, s: float) -> tuple[Vec3, Vec3, Vec3]:
        k = self._k
        phi = k * s
        c, sn = math.cos(phi), math.sin(phi)
        e1, e2, lin, ctr = self.e1, self.e2, self._lin, self.center
        r = self.radius
        ux, uy, uz = c * e1[0] + sn * e2[0], c * e1[1] + sn * e2[1], c * e1[2] + sn * e2[2]
        wx, wy, wz = c * e2[0] - sn * e1[0], c * e2[1] - sn * e1[1], c * e2[2] - sn * e1[2]
        rk, rkk = r * k, -r * k * k
        return ((ctr[0] + r * ux + s * lin[0], ctr[1] + r * uy + s * lin[1],
                 ctr[2] + r * uz + s * lin[2]),
                (rk * wx + lin[0], rk * wy + lin[1], rk * wz + lin[2]),
                (rkk * ux, rkk * uy, rkk * uz))

    def eval_many(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = np.asarray(s, dtype=float)
        return eval_arcs([self], np.zeros(len(s), dtype=int), s)

    @property
    def speed_max(self) -> float:
        # the turn and the rise make a unit vector; the drift adds at most |drift| / length
        return 1.0 + _norm(self.drift) / self.length

    @property
    def curvature_max(self) -> float:
        k = self._k
        return self.radius * k * k

    def tangent_start(self) -> Vec3:
        k, lin, e2 = self._k * self.radius, self._lin, self.e2
        return _unit((k * e2[0] + lin[0], k * e2[1] + lin[1], k * e2[2] + lin[2]))

    def tangent_end(self) -> Vec3:
        return _unit(self.at(self.length)[1])

    @property
    def planar(self) -> bool:
        """No rise and no drift to speak of: a circular arc in its plane."""
        return (abs(self.rise) <= _COPLANAR * self.length
                and _norm(self.drift) <= _COPLANAR * self.length)

    def sub(self, s0: float, s1: float) -> Arc | None:
        if s1 - s0 < MIN_LENGTH_M:
            return None
        start, end = self.point(s0), self.point(s1)
        return Arc.make(start, end, self.center, self.normal, self.angle * (s1 - s0)
                        / self.length, self.move)


def eval_lines(starts: FloatArray, dirs: FloatArray, index: np.ndarray[Any, Any],
               s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Lines ``index`` (rows of ``starts`` and ``dirs``) at their parameters ``s``."""
    u = dirs[index]
    return starts[index] + s[:, None] * u, u, np.zeros_like(u)


def eval_arcs(arcs: Sequence[Arc], index: np.ndarray[Any, Any], s: FloatArray
              ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Arcs ``index`` (of ``arcs``) at their parameters ``s``."""
    c = np.array([a.center for a in arcs])[index]
    e1 = np.array([a.e1 for a in arcs])[index]
    e2 = np.array([a.e2 for a in arcs])[index]
    lin = np.array([a._lin for a in arcs])[index]
    r = np.array([a.radius for a in arcs])[index][:, None]
    k = np.array([a._k for a in arcs])[index][:, None]
    phi = k * s[:, None]
    cs, sn = np.cos(phi), np.sin(phi)
    u = cs * e1 + sn * e2
    p = c + r * u + s[:, None] * lin
    d1 = r * k * (cs * e2 - sn * e1) + lin
    d2 = -r * k * k * u
    return p, d1, d2


def deflection_rad(t_in: Sequence[float], t_out: Sequence[float]) -> float:
    """Angle between two unit tangents [rad] (0: the path goes straight on)."""
    a, b = _vec(t_in), _vec(t_out)
    c = max(-1.0, min(1.0, _dot(a, b)))
    s = _norm(_cross(a, b))
    return math.atan2(s, c)


def corner_fillet(corner: Sequence[float], t_in: Sequence[float], t_out: Sequence[float],
                  tolerance_m: float, max_tangent_m: float
                  ) -> tuple[float, Arc] | None:
    """The circular blend of a corner between two lines, within ``tolerance_m`` of them.

    The arc is tangent to both lines; its largest distance from the programmed lines (at
    its middle) is r (1 - cos(phi / 2)) for a deflection phi, set to the tolerance, and its
    tangent length r tan(phi / 2) is at most ``max_tangent_m`` (half the shorter line, so
    neighbouring blends never overlap).

    Returns:
        (tangent length [m], the arc), or None when the corner is straight or reverses.
    """
    tx, ty, tz = t_in[0], t_in[1], t_in[2]
    ox, oy, oz = t_out[0], t_out[1], t_out[2]
    nx, ny, nz = ty * oz - tz * oy, tz * ox - tx * oz, tx * oy - ty * ox
    s = math.sqrt(nx * nx + ny * ny + nz * nz)
    c = tx * ox + ty * oy + tz * oz
    phi = math.atan2(s, c if c < 1.0 else 1.0)
    if phi < MIN_BLEND_RAD or phi > math.pi - 1e-9 or tolerance_m <= 0.0 or s <= 0.0:
        return None
    half = 0.5 * phi
    radius = tolerance_m / (1.0 - math.cos(half))
    tangent = radius * math.tan(half)
    if tangent > max_tangent_m:
        tangent = max_tangent_m
        radius = tangent / math.tan(half)
    if tangent < MIN_LENGTH_M:
        return None
    nx, ny, nz = nx / s, ny / s, nz / s
    # the arc starts along the incoming line (e2); e1 from the centre to its start
    e1 = (ty * nz - tz * ny, tz * nx - tx * nz, tx * ny - ty * nx)  # t_in x n
    ax, ay, az = corner[0] - tangent * tx, corner[1] - tangent * ty, corner[2] - tangent * tz
    center = (ax - radius * e1[0], ay - radius * e1[1], az - radius * e1[2])
    return tangent, Arc(radius * phi, -1, center, e1, (tx, ty, tz), (nx, ny, nz), radius, phi)


# -- blends of corners with arcs ---------------------------------------------------------

def _plane_of(a: Primitive, b: Primitive) -> Vec3 | None:
    """The common plane's normal of two primitives meeting at a corner, or None."""
    normals = [p.normal for p in (a, b) if isinstance(p, Arc)]
    if any(not p.planar for p in (a, b) if isinstance(p, Arc)):
        return None
    n = normals[0]
    for m in normals[1:]:
        if _norm(_cross(n, m)) > _COPLANAR:
            return None
    for p in (a, b):
        if isinstance(p, Line) and abs(_dot(p.direction, n)) > _COPLANAR:
            return None
    return n


class _Curve2:
    """A line or circle in the corner's plane coordinates (origin at the corner)."""

    __slots__ = ('center', 'direction', 'is_line', 'radius', 'sense')

    def __init__(self, is_line: bool, direction: tuple[float, float] = (0.0, 0.0),
                 center: tuple[float, float] = (0.0, 0.0), radius: float = 0.0,
                 sense: float = 1.0) -> None:
        self.is_line = is_line
        self.direction = direction
        self.center = center
        self.radius = radius
        self.sense = sense  # +1: the arc turns left (counterclockwise) in the plane


def _offset_meets(ca: _Curve2, cb: _Curve2, rho: float, side: float
                  ) -> tuple[float, float] | None:
    """Centre of the circle of radius ``rho`` on the turn's ``side`` of both curves,
    nearest to the corner (the origin)."""
    curves: list[tuple[str, tuple[float, float], Any]] = []
    for c in (ca, cb):
        if c.is_line:
            dx, dy = c.direction
            nx, ny = -dy * side, dx * side  # left normal times side
            curves.append(('line', (nx * rho, ny * rho), (dx, dy)))
        else:
            # the offset inwards (towards the centre) when the centre is on the turn's side
            inward = c.sense * side > 0
            r = c.radius - rho if inward else c.radius + rho
            if r <= 0.0:
                return None
            curves.append(('circle', c.center, r))
    (ka, pa, qa), (kb, pb, qb) = curves
    if ka == 'line' and kb == 'line':
        return None  # lines: the closed form (corner_fillet)
    if ka == 'circle' and kb == 'circle':
        return _circles_meet(pa, qa, pb, qb)
    if ka == 'line':
        return _line_circle_meet(pa, qa, pb, qb)
    return _line_circle_meet(pb, qb, pa, qa)


def _line_circle_meet(p: tuple[float, float], d: tuple[float, float],
                      c: tuple[float, float], r: float) -> tuple[float, float] | None:
    # p + t d on |x - c| = r: t^2 + 2 t (d.(p - c)) + |p - c|^2 - r^2 = 0
    wx, wy = p[0] - c[0], p[1] - c[1]
    b = d[0] * wx + d[1] * wy
    cc = wx * wx + wy * wy - r * r
    disc = b * b - cc
    if disc < 0.0:
        return None
    root = math.sqrt(disc)
    best = None
    for t in (-b - root, -b + root):
        x, y = p[0] + t * d[0], p[1] + t * d[1]
        if best is None or x * x + y * y < best[0] * best[0] + best[1] * best[1]:
            best = (x, y)
    return best


def _circles_meet(c1: tuple[float, float], r1: float, c2: tuple[float, float], r2: float
                  ) -> tuple[float, float] | None:
    dx, dy = c2[0] - c1[0], c2[1] - c1[1]
    d = math.hypot(dx, dy)
    if d <= 0.0 or d > r1 + r2 or d < abs(r1 - r2):
        return None
    a = (r1 * r1 - r2 * r2 + d * d) / (2.0 * d)
    h = math.sqrt(max(r1 * r1 - a * a, 0.0))
    mx, my = c1[0] + a * dx / d, c1[1] + a * dy / d
    best = None
    for sgn in (-1.0, 1.0):
        x, y = mx - sgn * h * dy / d, my + sgn * h * dx / d
        if best is None or x * x + y * y < best[0] * best[0] + best[1] * best[1]:
            best = (x, y)
    return best


def _foot(c: _Curve2, o: tuple[float, float]) -> tuple[float, float]:
    """The point of curve ``c`` nearest to ``o`` (the blend's tangent point)."""
    if c.is_line:
        t = o[0] * c.direction[0] + o[1] * c.direction[1]
        return (t * c.direction[0], t * c.direction[1])
    vx, vy = o[0] - c.center[0], o[1] - c.center[1]
    n = math.hypot(vx, vy)
    return (c.center[0] + c.radius * vx / n, c.center[1] + c.radius * vy / n)


def _distance_along(c: _Curve2, foot: tuple[float, float], incoming: bool) -> float:
    """Arc length from the corner (origin) back (incoming) or on (outgoing) to ``foot``."""
    if c.is_line:
        t = foot[0] * c.direction[0] + foot[1] * c.direction[1]
        return -t if incoming else t
    ax, ay = -c.center[0], -c.center[1]
    bx, by = foot[0] - c.center[0], foot[1] - c.center[1]
    ang = math.atan2(ax * by - ay * bx, ax * bx + ay * by)  # corner -> foot, ccw
    ang *= c.sense
    return c.radius * (-ang if incoming else ang)


def _curve_distance(c: _Curve2, extent: float, incoming: bool, x: FloatArray, y: FloatArray
                    ) -> FloatArray:
    """Distance of points to the curve's programmed part near the corner: from the
    corner ``extent`` [m] back (incoming) or on (outgoing)."""
    if c.is_line:
        dx, dy = c.direction
        t = x * dx + y * dy
        t = np.clip(t, -extent, 0.0) if incoming else np.clip(t, 0.0, extent)
        return np.hypot(x - t * dx, y - t * dy)
    vx, vy = x - c.center[0], y - c.center[1]
    ax, ay = -c.center[0], -c.center[1]
    ang = np.arctan2(ax * vy - ay * vx, ax * vx + ay * vy) * c.sense
    span = extent / c.radius
    lo, hi = (-span, 0.0) if incoming else (0.0, span)
    angc = np.clip(ang, lo, hi) * c.sense
    # the nearest point of the arc's part: at the clipped angle from the corner
    ca, sa = np.cos(angc), np.sin(angc)
    px = c.center[0] + ca * ax - sa * ay
    py = c.center[1] + sa * ax + ca * ay
    return np.hypot(x - px, y - py)


def blend_corner(a: Primitive, b: Primitive, tolerance_m: float, cap_a: float, cap_b: float
                 ) -> tuple[float, float, Arc] | None:
    """A circular blend of the corner where ``a`` ends and ``b`` starts, within
    ``tolerance_m`` of them, tangent to both, trimming at most ``cap_a`` [m] off the end of
    ``a`` and ``cap_b`` off the start of ``b``.

    Two lines: :func:`corner_fillet`'s closed form. With an arc (both in one plane, no
    helix): the circle of radius rho tangent to both curves on the inside of the turn
    (its centre where the curves' offsets by rho meet), with rho the largest (bisection)
    whose arc stays within the tolerance of the programmed curves (measured at samples,
    with a margin) and within the caps.

    Returns:
        (trim of a [m], trim of b [m], the blend), or None: no blend (a straight or
        reversing corner, curves out of one plane, no room).
    """
    if tolerance_m <= 0.0:
        return None
    if isinstance(a, Line) and isinstance(b, Line):
        fillet = corner_fillet(a.end, a.direction, b.direction, tolerance_m,
                               min(cap_a, cap_b))
        if fillet is None:
            return None
        return fillet[0], fillet[0], fillet[1]
    corner = a.end
    ta, tb = a.tangent_end(), b.tangent_start()
    cr = _cross(ta, tb)
    s = _norm(cr)
    phi = math.atan2(s, max(-1.0, min(1.0, _dot(ta, tb))))
    if phi < MIN_BLEND_RAD or phi > math.pi - 1e-6:
        return None
    n = _plane_of(a, b)
    if n is None:
        return None
    ex = ta
    ey = _cross(n, ex)
    side = 1.0 if _dot(cr, n) > 0.0 else -1.0  # +1: the path turns left about n

    def to2(p: Vec3) -> tuple[float, float]:
        d = _sub(p, corner)
        return (_dot(d, ex), _dot(d, ey))

    def curve(p: Primitive) -> _Curve2:
        if isinstance(p, Line):
            u = p.direction
            return _Curve2(True, direction=(_dot(u, ex), _dot(u, ey)))
        assert isinstance(p, Arc)
        return _Curve2(False, center=to2(p.center), radius=p.radius,
                       sense=1.0 if _dot(p.normal, n) > 0.0 else -1.0)

    ca, cb = curve(a), curve(b)
    target = _BLEND_SHARE * tolerance_m
    ext_a, ext_b = min(a.length, 4.0 * cap_a), min(b.length, 4.0 * cap_b)

    def attempt(rho: float) -> tuple[float, float, float, tuple[float, float]] | None:
        """(deviation, trim a, trim b, centre) of the blend of radius rho."""
        o = _offset_meets(ca, cb, rho, side)
        if o is None:
            return None
        fa, fb = _foot(ca, o), _foot(cb, o)
        trim_a, trim_b = _distance_along(ca, fa, True), _distance_along(cb, fb, False)
        if not (0.0 < trim_a <= cap_a and 0.0 < trim_b <= cap_b):
            return None
        a0 = math.atan2(fa[1] - o[1], fa[0] - o[0])
        a1 = math.atan2(fb[1] - o[1], fb[0] - o[0])
        sweep = (a1 - a0) * side
        sweep = sweep % (2.0 * math.pi)
        if not 0.0 < sweep < math.pi:
            return None
        # the deviation's largest value: where the distances to the two curves cross
        # (a kink) or a smooth maximum; sampled, then zoomed in around the largest sample
        lo_u, hi_u = 0.0, 1.0
        dev = 0.0
        for _ in range(4):
            u = np.linspace(lo_u, hi_u, _BLEND_SAMPLES)
            th = a0 + side * sweep * u
            x, y = o[0] + rho * np.cos(th), o[1] + rho * np.sin(th)
            d = np.minimum(_curve_distance(ca, ext_a, True, x, y),
                           _curve_distance(cb, ext_b, False, x, y))
            i = int(np.argmax(d))
            dev = max(dev, float(d[i]))
            lo_u, hi_u = u[max(i - 1, 0)], u[min(i + 1, len(u) - 1)]
        return dev, trim_a, trim_b, o

    # the line-line fillet's radius for this deflection: a first bracket
    hi = tolerance_m / (1.0 - math.cos(0.5 * phi))
    best = None
    lo = 0.0
    for _ in range(8):
        got = attempt(hi)
        if got is not None and got[0] <= target:
            best, lo = (hi, got), hi
            hi *= 2.0
        else:
            break
    for _ in range(40):
        mid = 0.5 * (lo + hi) if lo > 0.0 else 0.5 * hi
        got = attempt(mid)
        if got is not None and got[0] <= target:
            best, lo = (mid, got), mid
        else:
            hi = mid
        if lo > 0.0 and hi - lo <= 1e-4 * hi:
            break
    if best is None:
        return None
    rho, (_, trim_a, trim_b, o) = best

    def to3(p: tuple[float, float]) -> Vec3:
        return _add(corner, _add(_scale(ex, p[0]), _scale(ey, p[1])))

    center = to3(o)
    # the blend's ends are the trimmed curves' ends, exactly (its drift takes up the
    # round-off of the plane's coordinates)
    start, end = a.point(a.length - trim_a), b.point(trim_b)
    normal = _scale(n, side)
    e1 = _unit(_sub(start, center))
    r_end = _unit(_sub(end, center))
    sweep = math.atan2(_dot(_cross(e1, r_end), normal), _dot(e1, r_end))
    if (sweep <= 0.0 or rho * sweep < MIN_LENGTH_M
            or _norm(_sub(start, center)) < 1e3 * MIN_LENGTH_M):
        return None
    return trim_a, trim_b, Arc.make(start, end, center, normal, sweep, -1)


class Still(Line):
    """A pure rotary move: the tip stays at ``start_m`` while the tool tilts.

    Its parameter s runs over the tilt-space distance |delta (alpha, beta)| [rad] (its
    ``length``, in rad), so p'(s) = p''(s) = 0; the tilts are linear in s (the planner's
    segment carries them).
    """

    __slots__ = ()

    def __init__(self, length: float, move: int, start_m: Vec3) -> None:
        super().__init__(length, move, start_m, (0.0, 0.0, 0.0))

    def __repr__(self) -> str:
        return f'Still(length={self.length!r}, move={self.move}, start_m={self.start_m})'

    @property
    def speed_max(self) -> float:
        return 0.0

    def sub(self, s0: float, s1: float) -> Still | None:
        if s1 - s0 < MIN_LENGTH_M:
            return None
        return Still(s1 - s0, self.move, self.start_m)
