"""A tilted tool over the Z-map against its solid's definition and closed forms (no graph)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engraver_ros.core.tilted import VERTICAL_SINE, lowest_below_tip, lowest_surface, reach_m
from engraver_ros.core.tool import BallEnd, FlatEnd, Tool, VBit
from engraver_ros.core.workpiece import Stock, ZMap

MM = 1e-3
CELL = 0.02 * MM
TOOLS = (VBit(flutes=2, flute_length_m=3 * MM, angle_rad=math.radians(90), tip_flat_m=0.2 * MM),
         VBit(flutes=1, flute_length_m=3 * MM, angle_rad=math.radians(60), tip_flat_m=0.0),
         BallEnd(flutes=2, flute_length_m=3 * MM, ball_radius_m=0.5 * MM),
         FlatEnd(flutes=2, flute_length_m=3 * MM, diameter_m=1 * MM))
STOCK = Stock(min_xy_m=(0.0, 0.0), size_m=(10 * MM, 10 * MM, 5 * MM), top_z_m=0.0)


def axis(tilt: float, azimuth: float) -> tuple[float, float, float]:
    return (math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth),
            math.cos(tilt))


def inside(tool: Tool, a: np.ndarray, q: np.ndarray) -> bool:
    """The solid's definition, the tip at the origin: s in [0, L], rho <= radius(s)."""
    s = float(q @ a)
    rho = float(np.linalg.norm(q - s * a))
    if not -1e-15 <= s <= tool.flute_length_m + 1e-15:
        return False
    if isinstance(tool, VBit):
        return rho <= 0.5 * tool.tip_flat_m + s * math.tan(0.5 * tool.angle_rad) + 1e-15
    if isinstance(tool, BallEnd) and s <= tool.ball_radius_m:
        return float(np.linalg.norm(q - tool.ball_radius_m * a)) <= tool.ball_radius_m + 1e-15
    return rho <= tool.radius_m + 1e-15


@pytest.mark.parametrize('tool', TOOLS, ids=lambda t: type(t).__name__)
def test_a_vertical_axis_gives_the_tool_s_profile(tool: Tool) -> None:
    x, y = np.meshgrid(np.linspace(-1 * MM, 1 * MM, 81), np.linspace(-1 * MM, 1 * MM, 81))
    profile = tool.height_above_tip(np.hypot(x, y))
    inner = np.isfinite(profile) & (np.hypot(x, y) < tool.radius_m * (1 - 1e-9))
    got = lowest_surface(tool, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), x, y)
    np.testing.assert_allclose(got[inner], profile[inner], rtol=0, atol=1e-11)
    assert np.isinf(got[~np.isfinite(profile)]).all()


@pytest.mark.parametrize('tool', TOOLS, ids=lambda t: type(t).__name__)
@pytest.mark.parametrize(('tilt', 'azimuth'), [(0.35, 0.3), (0.6, 2.0)])
def test_the_lowest_point_is_the_solid_s_lowest_on_each_vertical_line(
        tool: Tool, tilt: float, azimuth: float) -> None:
    """At random lines: the point returned is in the solid, and a micrometre below it no
    point of the line is (bisected against the definition); lines that miss, miss."""
    a = np.array(axis(tilt, azimuth))
    rng = np.random.default_rng(7)
    points = rng.uniform(-1.2 * MM, 1.2 * MM, (25, 2))
    got = lowest_surface(tool, (0.0, 0.0, 0.0), tuple(a), points[:, 0], points[:, 1])
    high = tool.flute_length_m + tool.radius_m
    for (x, y), z in zip(points, got, strict=True):
        line = np.arange(-2 * MM, high, 5e-6)
        hits = [h for h in line if inside(tool, a, np.array([x, y, h]))]
        if not math.isfinite(z):
            assert not hits
            continue
        assert inside(tool, a, np.array([x, y, z + 1e-12]))
        assert not inside(tool, a, np.array([x, y, z - 1e-9]))
        assert not hits or hits[0] >= z - 1e-12


@pytest.mark.parametrize('tool', TOOLS, ids=lambda t: type(t).__name__)
def test_the_bounds_hold_every_point_of_the_tool_below_the_top(tool: Tool) -> None:
    """Points of the solid's surface: none lower than lowest_below_tip, none below the top
    face (the tip 0.3 mm under it) further out than reach_m."""
    for tilt in (0.0, 0.35, 0.8):
        a = np.array(axis(tilt, 1.0))
        e1 = np.cross(a, [0.0, 0.0, 1.0] if tilt else [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        s, phi = np.meshgrid(np.linspace(0, tool.flute_length_m, 301),
                             np.linspace(0, 2 * math.pi, 361))
        if isinstance(tool, BallEnd):
            radius = np.where(s < tool.ball_radius_m, np.sqrt(np.maximum(
                tool.ball_radius_m ** 2 - (tool.ball_radius_m - s) ** 2, 0.0)), tool.radius_m)
        else:
            radius = np.vectorize(tool.radius_at)(s)
        q = (s[..., None] * a + radius[..., None] * (np.cos(phi)[..., None] * e1
                                                     + np.sin(phi)[..., None] * e2))
        assert q[..., 2].min() >= -lowest_below_tip(tool, tuple(a)) - 1e-15
        below = q[..., 2] < 0.3 * MM
        assert np.hypot(q[..., 0], q[..., 1])[below].max() <= reach_m(tool, 0.3 * MM,
                                                                      tuple(a)) + 1e-15


def test_a_tilted_ball_end_cuts_the_groove_of_its_sphere() -> None:
    """Engaged less than its radius only the sphere cuts: tilted, the groove is the one a
    vertical ball end cuts with its sphere's centre on the same line, to 0.1 um (the
    tilted sweep samples its sub-poses half a cell apart; the vertical one is exact)."""
    ball, a = TOOLS[2], axis(0.3, 2.0)
    tilted, vertical = ZMap(STOCK, CELL), ZMap(STOCK, CELL)
    r = ball.ball_radius_m
    start, end = (2 * MM, 5 * MM, -0.3 * MM), (8 * MM, 5.5 * MM, -0.3 * MM)
    tilted.cut(ball, start, end, (a, a))
    drop = r * (1.0 - a[2])  # the sphere's bottom below the tip
    shift = (r * a[0], r * a[1], -drop)
    vertical.cut(ball, tuple(p + d for p, d in zip(start, shift, strict=True)),
                 tuple(p + d for p, d in zip(end, shift, strict=True)))
    whole = (0, tilted.shape[0], 0, tilted.shape[1])
    np.testing.assert_allclose(tilted.heights(*whole), vertical.heights(*whole), rtol=0,
                               atol=1e-7)
    assert tilted.removed_volume_m3() > 0.0


def test_a_v_bit_tilted_across_its_groove_cuts_the_cone_s_projection() -> None:
    """A 90-degree V-bit tilted by 20 degrees across a groove along x: the section is the
    cone's projection on the y-z plane: the tilted flat between the flanks, the one on the
    side the axis leans to at 45 + 20 degrees from the vertical, the other at 45 - 20;
    every cell of the section within 0.5 um (the sweep's sub-poses are a quarter cell
    apart along the groove)."""
    vbit, tau, half = TOOLS[0], math.radians(20), math.radians(45)
    a = (0.0, -math.sin(tau), math.cos(tau))  # alpha = 20 deg: Rx(alpha) ez leans to -y
    zmap = ZMap(STOCK, CELL)
    y0, depth = 5 * MM + 0.5 * CELL, 0.3 * MM
    zmap.cut(vbit, (2 * MM, y0, -depth), (8 * MM, y0, -depth), (a, a))
    i = int(5 * MM / CELL)
    h = zmap.heights(i, i + 1, 0, zmap.shape[1])[0]
    _, y = zmap.centre(np.full(zmap.shape[1], i), np.arange(zmap.shape[1]))
    f = 0.5 * vbit.tip_flat_m
    (ly, lz), (ry, rz) = (-f * math.cos(tau), -f * math.sin(tau)), (f * math.cos(tau),
                                                                   f * math.sin(tau))
    v = y - y0
    section = np.where(v < ly, lz + (ly - v) / math.tan(half + tau),
                       np.where(v > ry, rz + (v - ry) / math.tan(half - tau),
                                lz + (v - ly) * math.tan(tau)))
    np.testing.assert_allclose(h, np.minimum(section - depth, 0.0), rtol=0, atol=5e-7)
    assert h.min() < -depth - 0.9 * f * math.sin(tau)  # the flat's lower end


def test_an_axis_within_the_vertical_sine_is_the_vertical_cut_bit_for_bit() -> None:
    tool = TOOLS[0]
    near = (0.5 * VERTICAL_SINE, 0.0, math.sqrt(1 - 0.25 * VERTICAL_SINE ** 2))
    plain, tilted = ZMap(STOCK, CELL), ZMap(STOCK, CELL)
    plain.cut(tool, (2 * MM, 5 * MM, -0.3 * MM), (8 * MM, 5 * MM, -0.3 * MM))
    tilted.cut(tool, (2 * MM, 5 * MM, -0.3 * MM), (8 * MM, 5 * MM, -0.3 * MM), (near, near))
    for key, block in plain.tiles.items():
        np.testing.assert_array_equal(tilted.tiles[key], block)
    with pytest.raises(ValueError, match='the tool axis must point up'):
        lowest_surface(tool, (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), np.zeros(1), np.zeros(1))


@pytest.mark.parametrize('tool', TOOLS, ids=lambda t: type(t).__name__)
def test_the_compiled_sweep_is_the_lowest_surface_over_its_sub_poses(tool: Tool) -> None:
    """One plant step (20 um, the axis turning 1 mrad): every cell is the lowest of
    lowest_surface over the step's three sub-poses, to 1e-15 m."""
    a0 = np.array(axis(0.35, 0.7))
    a1 = np.array(axis(0.351, 0.7))
    start, end = np.array([5 * MM, 5 * MM, -0.3 * MM]), np.array([5.02 * MM, 5 * MM, -0.3 * MM])
    zmap = ZMap(STOCK, CELL)
    zmap.cut(tool, tuple(start), tuple(end), (tuple(a0), tuple(a1)))
    i, j = np.meshgrid(np.arange(zmap.shape[0]), np.arange(zmap.shape[1]), indexing='ij')
    x, y = zmap.centre(i, j)
    expected = np.full(x.shape, np.inf)
    for k in np.linspace(0.0, 1.0, 3):
        a = a0 + k * (a1 - a0)
        tip = start + k * (end - start)
        unit = tuple(a / np.linalg.norm(a))
        expected = np.minimum(expected, lowest_surface(tool, tuple(tip), unit, x, y))
    expected = np.minimum(expected, STOCK.top_z_m)
    np.testing.assert_allclose(zmap.heights(0, zmap.shape[0], 0, zmap.shape[1]), expected,
                               rtol=0, atol=1e-15)
    assert zmap.removed_volume_m3() > 0.0
