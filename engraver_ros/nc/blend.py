"""Corner blends: the circular arc that replaces a corner under G64, tangent to both
curves and within the path tolerance of them (two lines: a closed form; a line and an
arc, or two arcs, in one plane: the largest radius found by bisection)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..core.validate import FloatArray
from .geometry import COPLANAR, MIN_LENGTH_M, Arc, Line, Primitive
from .vectors import Vec3, add, cross, dot, norm, scale, sub, unit

__all__ = ['MIN_BLEND_RAD', 'blend_corner', 'corner_fillet']

#: Corners that turn less than this [rad] are not blended (the path nearly goes straight
#: on: a blend's centre would lie far away, its points lost to round-off); they pass at
#: the planner's corner speed.
MIN_BLEND_RAD = 1.0e-7
#: Samples along a candidate blend when its deviation from the programmed curves is
#: measured (blends that involve an arc), and the share of the tolerance it may use (the
#: rest covers the deviation between the samples).
_BLEND_SAMPLES = 24
_BLEND_SHARE = 0.999

#: A trial blend: (deviation [m], trim of a [m], trim of b [m], centre in the plane).
_Trial = tuple[float, float, float, tuple[float, float]]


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
        if norm(cross(n, m)) > COPLANAR:
            return None
    for p in (a, b):
        if isinstance(p, Line) and abs(dot(p.direction, n)) > COPLANAR:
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


class _Corner:
    """A corner's plane: origin at the corner, ex along the incoming tangent, ey = n x ex,
    the deflection phi [rad] and the side of the turn (+1: left about the normal n)."""

    __slots__ = ('corner', 'ex', 'ey', 'n', 'phi', 'side')

    def __init__(self, corner: Vec3, ex: Vec3, ey: Vec3, n: Vec3, side: float,
                 phi: float) -> None:
        self.corner, self.ex, self.ey, self.n = corner, ex, ey, n
        self.side, self.phi = side, phi

    def to2(self, p: Vec3) -> tuple[float, float]:
        d = sub(p, self.corner)
        return (dot(d, self.ex), dot(d, self.ey))

    def to3(self, p: tuple[float, float]) -> Vec3:
        return add(self.corner, add(scale(self.ex, p[0]), scale(self.ey, p[1])))

    def curve(self, p: Primitive) -> _Curve2:
        if isinstance(p, Line):
            u = p.direction
            return _Curve2(True, direction=(dot(u, self.ex), dot(u, self.ey)))
        assert isinstance(p, Arc)
        return _Curve2(False, center=self.to2(p.center), radius=p.radius,
                       sense=1.0 if dot(p.normal, self.n) > 0.0 else -1.0)


def _corner_of(a: Primitive, b: Primitive) -> _Corner | None:
    """The plane of the corner where ``a`` ends and ``b`` starts; None: a straight or
    reversing corner, or curves out of one plane."""
    corner = a.end
    ta, tb = a.tangent_end(), b.tangent_start()
    cr = cross(ta, tb)
    s = norm(cr)
    phi = math.atan2(s, max(-1.0, min(1.0, dot(ta, tb))))
    if phi < MIN_BLEND_RAD or phi > math.pi - 1e-6:
        return None
    n = _plane_of(a, b)
    if n is None:
        return None
    ex = ta
    ey = cross(n, ex)
    side = 1.0 if dot(cr, n) > 0.0 else -1.0  # +1: the path turns left about n
    return _Corner(corner, ex, ey, n, side, phi)


def _attempt(ca: _Curve2, cb: _Curve2, side: float, rho: float, cap_a: float, cap_b: float,
             ext_a: float, ext_b: float) -> _Trial | None:
    """(deviation, trim a, trim b, centre) of the blend of radius rho, None: none fits."""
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


def _largest_radius(attempt: Callable[[float], _Trial | None], tolerance_m: float,
                    phi: float) -> tuple[float, _Trial] | None:
    """The largest radius whose blend stays within the tolerance share, with its trial:
    doubled from the line-line fillet's radius, then bisected."""
    target = _BLEND_SHARE * tolerance_m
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
    return best


def _blend_arc(a: Primitive, b: Primitive, frame: _Corner, rho: float, trim_a: float,
               trim_b: float, o: tuple[float, float]) -> tuple[float, float, Arc] | None:
    """The blend of radius ``rho`` and centre ``o`` (plane coordinates) as an arc from
    the trimmed end of ``a`` to the trimmed start of ``b``."""
    center = frame.to3(o)
    # the blend's ends are the trimmed curves' ends, exactly (its drift takes up the
    # round-off of the plane's coordinates)
    start, end = a.point(a.length - trim_a), b.point(trim_b)
    normal = scale(frame.n, frame.side)
    e1 = unit(sub(start, center))
    r_end = unit(sub(end, center))
    sweep = math.atan2(dot(cross(e1, r_end), normal), dot(e1, r_end))
    if (sweep <= 0.0 or rho * sweep < MIN_LENGTH_M
            or norm(sub(start, center)) < 1e3 * MIN_LENGTH_M):
        return None
    return trim_a, trim_b, Arc.make(start, end, center, normal, sweep, -1)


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
    frame = _corner_of(a, b)
    if frame is None:
        return None
    ca, cb = frame.curve(a), frame.curve(b)
    ext_a, ext_b = min(a.length, 4.0 * cap_a), min(b.length, 4.0 * cap_b)
    best = _largest_radius(
        lambda rho: _attempt(ca, cb, frame.side, rho, cap_a, cap_b, ext_a, ext_b),
        tolerance_m, frame.phi)
    if best is None:
        return None
    rho, (_, trim_a, trim_b, o) = best
    return _blend_arc(a, b, frame, rho, trim_a, trim_b, o)
