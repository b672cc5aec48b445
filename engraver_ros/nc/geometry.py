"""Path primitives of the planner: lines and (helical) arcs by arc length.

Scalar evaluation (:meth:`Primitive.at`) is plain float arithmetic on tuples: the planner
calls it once per control period and per primitive while it plans, where numpy's per-call
cost would dominate. :func:`eval_lines` and :func:`eval_arcs` evaluate many primitives at
many parameters at once (the planner's bounds and workspace check). Corner blends are
:mod:`.blend`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..core.validate import FloatArray
from .vectors import Vec3, add, axpy, cross, dot, norm, scale, sub, unit, vec3

__all__ = ['COPLANAR', 'MIN_LENGTH_M', 'Arc', 'Line', 'Primitive', 'Still', 'deflection_rad',
           'eval_arcs', 'eval_lines']

#: Below this length [m] a primitive is dropped (it is a point).
MIN_LENGTH_M = 1.0e-9
#: Arcs and lines count as coplanar (an arc corner can be blended) within this [-].
COPLANAR = 1.0e-9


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
        return unit(self.at(s)[1])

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
        a3, b3 = vec3(a), vec3(b)
        d = sub(b3, a3)
        n = norm(d)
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
        self._lin = scale(axpy(rise, normal, drift), 1.0 / length)

    def __repr__(self) -> str:
        return (f'Arc(length={self.length!r}, move={self.move}, center={self.center}, '
                f'e1={self.e1}, e2={self.e2}, normal={self.normal}, radius={self.radius!r}, '
                f'angle={self.angle!r}, rise={self.rise!r}, drift={self.drift})')

    @staticmethod
    def make(start: Sequence[float], end: Sequence[float], center: Sequence[float],
             normal: Sequence[float], angle: float, move: int) -> Arc:
        """The arc of a canonical arc move (start, end, centre in start's plane [m])."""
        s3, e3, c3 = vec3(start), vec3(end), vec3(center)
        n = unit(vec3(normal))
        r_vec = sub(s3, c3)
        r_vec = axpy(-dot(r_vec, n), n, r_vec)
        radius = norm(r_vec)
        if radius < MIN_LENGTH_M:
            raise ValueError('arc radius is zero')
        e1 = scale(r_vec, 1.0 / radius)
        e2 = cross(n, e1)
        rise = dot(sub(e3, s3), n)
        c_plane = axpy(dot(sub(s3, c3), n), n, c3)
        ca, sa = math.cos(angle), math.sin(angle)
        nominal_end = add(add(c_plane, scale(axpy(ca, e1, scale(e2, sa)), radius)),
                           scale(n, rise))
        drift = sub(e3, nominal_end)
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
        return 1.0 + norm(self.drift) / self.length

    @property
    def curvature_max(self) -> float:
        k = self._k
        return self.radius * k * k

    def tangent_start(self) -> Vec3:
        k, lin, e2 = self._k * self.radius, self._lin, self.e2
        return unit((k * e2[0] + lin[0], k * e2[1] + lin[1], k * e2[2] + lin[2]))

    def tangent_end(self) -> Vec3:
        return unit(self.at(self.length)[1])

    @property
    def planar(self) -> bool:
        """No rise and no drift to speak of: a circular arc in its plane."""
        return (abs(self.rise) <= COPLANAR * self.length
                and norm(self.drift) <= COPLANAR * self.length)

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
    a, b = vec3(t_in), vec3(t_out)
    c = max(-1.0, min(1.0, dot(a, b)))
    s = norm(cross(a, b))
    return math.atan2(s, c)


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
