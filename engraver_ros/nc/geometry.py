"""Path primitives of the planner: lines and (helical) arcs by arc length, and corner blends."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.validate import FloatArray

__all__ = ['Arc', 'Line', 'Primitive', 'corner_fillet', 'deflection_rad']

#: Below this length [m] a primitive is dropped (it is a point).
MIN_LENGTH_M = 1.0e-9


@dataclass(frozen=True)
class Primitive:
    """A curve p(s), 0 <= s <= length [m], with p'(s) and p''(s) exact derivatives.

    For lines and circles s is the arc length (|p'| = 1); an arc whose end radius differs
    from its start radius (within the interpreter's tolerance) spreads the difference
    linearly over its angle, so |p'| departs from 1 by at most that difference over the
    arc's length (``speed_max`` says by how much).
    """

    length: float
    move: int
    """Index of the canonical move this primitive belongs to (-1: a corner blend)."""

    def eval(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position [m], p'(s) [-] and p''(s) [1/m] at ``s``."""
        p, d1, d2 = self.eval_many(np.array([s]))
        return p[0], d1[0], d2[0]

    def eval_many(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`eval` at each of the (N,) values ``s``: three (N, 3) arrays."""
        raise NotImplementedError

    @property
    def start(self) -> FloatArray:
        """p(0) [m]."""
        return self.eval(0.0)[0]

    @property
    def end(self) -> FloatArray:
        """p(length) [m]."""
        return self.eval(self.length)[0]

    def tangent(self, s: float) -> FloatArray:
        """Unit tangent at ``s``."""
        d1 = self.eval(s)[1]
        return d1 / np.linalg.norm(d1)

    @property
    def speed_max(self) -> float:
        """Largest |p'| over the primitive (1 for lines and circles)."""
        return 1.0

    @property
    def curvature_max(self) -> float:
        """Largest |p''| over the primitive [1/m]."""
        return 0.0


@dataclass(frozen=True)
class Line(Primitive):
    """p(s) = start + s u."""

    start_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)

    @staticmethod
    def between(a: FloatArray, b: FloatArray, move: int) -> Line | None:
        """The line from ``a`` to ``b`` [m], or None when they coincide."""
        d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
        n = float(np.linalg.norm(d))
        if n < MIN_LENGTH_M:
            return None
        u = d / n
        return Line(length=n, move=move, start_m=tuple(float(x) for x in a),  # type: ignore[arg-type]
                    direction=tuple(float(x) for x in u))  # type: ignore[arg-type]

    def eval_many(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = np.asarray(s, dtype=float)[:, None]
        u = np.array(self.direction)
        p = np.array(self.start_m) + s * u
        return p, np.broadcast_to(u, p.shape).copy(), np.zeros_like(p)


@dataclass(frozen=True)
class Arc(Primitive):
    """A circular arc about ``center`` turning right-handed about ``normal``, with a rise.

    p(phi) = c + r (cos phi e1 + sin phi e2) + (phi / angle) (rise n + drift), with phi =
    angle s / length. ``drift`` (perpendicular to nothing in particular, at most the
    interpreter's 0.028 mm) makes the arc end exactly where the program's end point is.
    """

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    e1: tuple[float, float, float] = (1.0, 0.0, 0.0)
    e2: tuple[float, float, float] = (0.0, 1.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    radius: float = 1.0
    angle: float = 1.0
    rise: float = 0.0
    drift: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @staticmethod
    def make(start: FloatArray, end: FloatArray, center: FloatArray, normal: FloatArray,
             angle: float, move: int) -> Arc:
        """The arc of a canonical arc move (start, end, centre in start's plane [m])."""
        start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        c, n = np.asarray(center, dtype=float), np.asarray(normal, dtype=float)
        n = n / np.linalg.norm(n)
        r_vec = start - c
        r_vec = r_vec - n * float(r_vec @ n)
        radius = float(np.linalg.norm(r_vec))
        if radius < MIN_LENGTH_M:
            raise ValueError('arc radius is zero')
        e1 = r_vec / radius
        e2 = np.cross(n, e1)
        rise = float((end - start) @ n)
        nominal_end = c + radius * (math.cos(angle) * e1 + math.sin(angle) * e2) + rise * n
        drift = end - nominal_end
        length = math.hypot(radius * angle, rise)

        def t3(v: FloatArray) -> tuple[float, float, float]:
            return (float(v[0]), float(v[1]), float(v[2]))

        return Arc(length=length, move=move, center=t3(c + n * float((start - c) @ n)),
                   e1=t3(e1), e2=t3(e2), normal=t3(n), radius=radius, angle=float(angle),
                   rise=rise, drift=t3(drift))

    def eval_many(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = np.asarray(s, dtype=float)
        k = self.angle / self.length  # dphi/ds
        phi = k * s
        c, sn = np.cos(phi)[:, None], np.sin(phi)[:, None]
        e1, e2 = np.array(self.e1), np.array(self.e2)
        lin = (self.rise * np.array(self.normal) + np.array(self.drift)) / self.length
        r = self.radius
        p = np.array(self.center) + r * (c * e1 + sn * e2) + s[:, None] * lin
        d1 = r * k * (-sn * e1 + c * e2) + lin
        d2 = -r * k * k * (c * e1 + sn * e2)
        return p, d1, d2

    @property
    def speed_max(self) -> float:
        # the turn and the rise make a unit vector; the drift adds at most |drift| / length
        return 1.0 + float(np.linalg.norm(self.drift)) / self.length

    @property
    def curvature_max(self) -> float:
        k = self.angle / self.length
        return self.radius * k * k


def deflection_rad(t_in: FloatArray, t_out: FloatArray) -> float:
    """Angle between two unit tangents [rad] (0: the path goes straight on)."""
    c = float(np.clip(np.dot(t_in, t_out), -1.0, 1.0))
    s = float(np.linalg.norm(np.cross(t_in, t_out)))
    return math.atan2(s, c)


def corner_fillet(corner: FloatArray, t_in: FloatArray, t_out: FloatArray,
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
    phi = deflection_rad(t_in, t_out)
    if phi < 1e-12 or phi > math.pi - 1e-9 or tolerance_m <= 0.0:
        return None
    half = 0.5 * phi
    radius = tolerance_m / (1.0 - math.cos(half))
    tangent = radius * math.tan(half)
    if tangent > max_tangent_m:
        tangent = max_tangent_m
        radius = tangent / math.tan(half)
    if tangent < MIN_LENGTH_M:
        return None
    corner = np.asarray(corner, dtype=float)
    a = corner - tangent * t_in
    b = corner + tangent * t_out
    normal = np.cross(t_in, t_out)
    normal = normal / np.linalg.norm(normal)
    center = a + radius * np.cross(normal, t_in)
    return tangent, Arc.make(a, b, center, normal, phi, -1)
