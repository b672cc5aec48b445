"""The workpiece's Z-map and the tools' shapes against closed forms (no graph)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from engraver_ros.core.tool import BallEnd, FlatEnd, Tool, VBit
from engraver_ros.core.workpiece import Stock, ZMap

MM = 1e-3
CELL = 0.02 * MM
#: a 10 x 10 mm stock, 5 mm deep, its top at z = 0
STOCK = Stock(min_xy_m=(0.0, 0.0), size_m=(10 * MM, 10 * MM, 5 * MM), top_z_m=0.0)
#: the grooves run along x at this y: a line of cell centres (j = 250)
Y0 = 250.5 * CELL


def groove(tool: Tool, depth: float, steps: int = 1) -> ZMap:
    """A straight groove from x = 1 mm to 9 mm at ``depth`` below the top, in ``steps``
    equal segments (as the plant cuts it, one per step)."""
    zmap = ZMap(STOCK, CELL)
    xs = np.linspace(1 * MM, 9 * MM, steps + 1)
    for a, b in itertools.pairwise(xs):
        zmap.cut(tool, (float(a), Y0, -depth), (float(b), Y0, -depth))
    return zmap


def section(zmap: ZMap, x: float = 5 * MM) -> tuple[np.ndarray, np.ndarray]:
    """The cell centres' y [m] and heights [m] across the groove at ``x``."""
    i = int(x / CELL)
    heights = zmap.heights(i, i + 1, 0, zmap.shape[1])[0]
    _, y = zmap.centre(np.full(zmap.shape[1], i), np.arange(zmap.shape[1]))
    return y, heights


def flank_width(zmap: ZMap) -> float:
    """The groove's width at the top face: each flank's line through its two outermost cut
    cells, extended to the top (exact for a straight flank) [m]."""
    y, h = section(zmap)
    cut = np.flatnonzero(h < STOCK.top_z_m)
    edges = []
    for outer, inner in ((cut[0], cut[0] + 1), (cut[-1], cut[-1] - 1)):
        slope = (h[outer] - h[inner]) / (y[outer] - y[inner])
        edges.append(y[outer] + (STOCK.top_z_m - h[outer]) / slope)
    return float(edges[1] - edges[0])


@pytest.mark.parametrize(('angle_deg', 'flat_mm'), [(90.0, 0.0), (60.0, 0.1), (30.0, 0.05)])
def test_a_v_groove_has_the_depth_and_width_of_its_cone(angle_deg: float, flat_mm: float) -> None:
    depth = 0.3 * MM
    tool = VBit(flutes=2, flute_length_m=3 * MM, angle_rad=math.radians(angle_deg),
                tip_flat_m=flat_mm * MM)
    zmap = groove(tool, depth)
    _, h = section(zmap)
    assert STOCK.top_z_m - h.min() == pytest.approx(depth, abs=1e-12)
    expected = flat_mm * MM + 2 * depth * math.tan(math.radians(angle_deg) / 2)
    assert abs(flank_width(zmap) - expected) < 0.01 * MM


def test_a_ball_end_groove_s_section_is_its_circle() -> None:
    depth, radius = 0.3 * MM, 0.5 * MM
    zmap = groove(BallEnd(flutes=2, flute_length_m=2 * MM, ball_radius_m=radius), depth)
    y, h = section(zmap)
    r = np.abs(y - Y0)
    circle = -depth + radius - np.sqrt(np.maximum(radius ** 2 - r ** 2, 0.0))
    inside = circle < STOCK.top_z_m
    np.testing.assert_allclose(h[inside], circle[inside], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(h[~inside], STOCK.top_z_m)


def test_a_flat_end_slot_has_the_tool_s_width_and_a_flat_floor() -> None:
    depth, diameter = 0.2 * MM, 1.0 * MM
    zmap = groove(FlatEnd(flutes=2, flute_length_m=2 * MM, diameter_m=diameter), depth)
    y, h = section(zmap)
    cut = np.flatnonzero(h < STOCK.top_z_m)
    assert diameter - CELL <= y[cut[-1]] - y[cut[0]] <= diameter
    np.testing.assert_array_equal(h[cut], -depth)


def test_the_removed_volume_is_the_swept_volume_and_steps_change_nothing() -> None:
    """A V-groove's volume: its section times the length plus the cone of the two ends
    (within 1 %); cut in 400 segments, the surface is the one cut in one."""
    depth, length = 0.3 * MM, 8 * MM
    tool = VBit(flutes=2, flute_length_m=3 * MM, angle_rad=math.radians(90.0))
    whole, stepped = groove(tool, depth), groove(tool, depth, steps=400)
    expected = length * depth ** 2 + math.pi / 3 * depth ** 3  # tan(45 deg) = 1
    assert whole.removed_volume_m3() == pytest.approx(expected, rel=0.01)
    assert stepped.removed_volume_m3() == pytest.approx(whole.removed_volume_m3(), rel=1e-9)
    np.testing.assert_allclose(stepped.heights(0, 500, 0, 500), whole.heights(0, 500, 0, 500),
                               rtol=0, atol=1e-12)


def test_a_plunge_leaves_the_tool_s_own_shape() -> None:
    depth = 0.4 * MM
    tool = BallEnd(flutes=2, flute_length_m=2 * MM, ball_radius_m=0.5 * MM)
    zmap = ZMap(STOCK, CELL)
    x0 = 250.5 * CELL
    zmap.cut(tool, (x0, Y0, 0.5 * MM), (x0, Y0, -depth))
    i, j = np.meshgrid(np.arange(200, 301), np.arange(200, 301), indexing='ij')
    x, y = zmap.centre(i, j)
    shape = np.minimum(-depth + tool.height_above_tip(np.hypot(x - x0, y - Y0)), 0.0)
    np.testing.assert_allclose(zmap.heights(200, 301, 200, 301), shape, rtol=0, atol=1e-12)


def test_no_removal_in_air_and_memory_only_where_the_tool_went() -> None:
    tool = VBit(flutes=2, flute_length_m=3 * MM)
    big = Stock(min_xy_m=(0.0, 0.0), size_m=(0.46, 0.35, 0.02), top_z_m=0.0)
    zmap = ZMap(big, CELL)
    assert zmap.cut(tool, (0.1, 0.1, 1e-4), (0.2, 0.1, 1e-6)) == 0.0
    assert zmap.tiles == {}
    zmap.cut(tool, (0.1, 0.1, -0.3 * MM), (0.2, 0.1, -0.3 * MM))  # 100 mm of groove
    full = zmap.shape[0] * zmap.shape[1] * 8
    assert zmap.touched_bytes < 0.002 * full  # a strip of tiles, not the 460 x 350 mm


def test_the_stock_bottom_bounds_the_cut_and_bad_shapes_are_refused() -> None:
    thin = Stock(min_xy_m=(0.0, 0.0), size_m=(2 * MM, 2 * MM, 0.1 * MM), top_z_m=0.0)
    zmap = ZMap(thin, CELL)
    zmap.cut(FlatEnd(flutes=2, flute_length_m=1 * MM, diameter_m=0.5 * MM),
             (1 * MM, 1 * MM, -0.5 * MM), (1.5 * MM, 1 * MM, -0.5 * MM))
    assert zmap.heights(0, 100, 0, 100).min() == pytest.approx(-0.1 * MM, abs=1e-15)
    for make, match in ((lambda: VBit(flutes=0, flute_length_m=1e-3), 'flutes'),
                        (lambda: VBit(flutes=2, flute_length_m=1e-3, angle_rad=0.0), 'angle_rad'),
                        (lambda: BallEnd(flutes=2, flute_length_m=-1.0), 'flute_length_m'),
                        (lambda: FlatEnd(flutes=2, flute_length_m=1e-3, diameter_m=0.0),
                         'diameter_m'),
                        (lambda: Stock((0.0, 0.0), (1.0, 0.0, 1.0), 0.0), 'size_m'),
                        (lambda: ZMap(STOCK, 0.0), 'cell_m')):
        with pytest.raises(ValueError, match=match):
            make()


@pytest.mark.parametrize('tool', [
    VBit(flutes=2, flute_length_m=3 * MM, angle_rad=math.radians(60.0), tip_flat_m=0.1 * MM),
    BallEnd(flutes=2, flute_length_m=3 * MM, ball_radius_m=0.5 * MM),
    FlatEnd(flutes=2, flute_length_m=3 * MM, diameter_m=0.8 * MM),
], ids=['v_bit', 'ball_end', 'flat_end'])
def test_a_groove_s_cross_section_is_the_tool_s_and_gives_back_its_depth(tool: Tool) -> None:
    """The section the Z-map cut (cells times their depth) equals groove_area_m2 within one
    cell's column of the full depth (a cell centred on the edge may fall either side);
    engaged_depth_m inverts it (round trip), also past a ball's equator."""
    depth = 0.3 * MM
    _, h = section(groove(tool, depth))
    cut_area = float(np.sum(STOCK.top_z_m - h) * CELL)
    assert abs(cut_area - tool.groove_area_m2(depth)) <= CELL * depth * (1 + 1e-9)
    for d in (0.05 * MM, 0.3 * MM, 0.7 * MM, 2.9 * MM):
        assert tool.engaged_depth_m(tool.groove_area_m2(d)) == pytest.approx(d, abs=1e-12)
    assert tool.engaged_depth_m(0.0) == 0.0
    assert tool.engaged_depth_m(1.0) == tool.flute_length_m  # capped at the flutes


def test_groove_areas_meet_their_closed_forms() -> None:
    v = VBit(flutes=1, flute_length_m=3 * MM, angle_rad=math.radians(90.0), tip_flat_m=0.2 * MM)
    assert v.groove_area_m2(0.3 * MM) == pytest.approx(0.2 * MM * 0.3 * MM + (0.3 * MM) ** 2,
                                                       rel=1e-14)
    ball = BallEnd(flutes=2, flute_length_m=3 * MM, ball_radius_m=0.5 * MM)
    assert ball.groove_area_m2(0.5 * MM) == pytest.approx(math.pi * (0.5 * MM) ** 2 / 2,
                                                          rel=1e-14)  # half the circle
    assert ball.groove_area_m2(1.5 * MM) == pytest.approx(
        math.pi * (0.5 * MM) ** 2 / 2 + 1 * MM * 1 * MM, rel=1e-14)  # then the walls


def test_a_workpiece_section_is_read_strictly_with_documented_defaults() -> None:
    from engraver_ros.core.material import material
    from engraver_ros.core.workpiece import WorkpieceSpec

    spec = WorkpieceSpec.from_mapping({'material': 'mdf'})
    assert spec.material == material('mdf') and spec.cell_m == 2e-5
    stock = spec.stock((0.0, 0.0, -0.5))
    assert stock == Stock(min_xy_m=(-0.24, -0.185), size_m=(0.48, 0.37, 0.02), top_z_m=-0.5)
    moved = WorkpieceSpec.from_mapping({'material': 'pmma', 'stock_centre_m': [0.01, -0.02],
                                        'stock_top_m': -0.001, 'stock_size_m': [0.1, 0.1, 0.01]})
    assert moved.stock((0.0, 0.0, -0.5)) == Stock((-0.04, -0.07), (0.1, 0.1, 0.01), -0.501)
    for values, match in (({}, 'the workpiece section needs a material'),
                          ({'material': 'oak'}, "material: unknown material 'oak'"),
                          ({'material': 'mdf', 'cell': 1e-5}, 'unknown workpiece key cell'),
                          ({'material': 'mdf', 'stock_size_m': [0.1, 0.1]},
                           r'stock_size_m must be 3 number\(s\)'),
                          ({'material': 'mdf', 'cell_m': 0.0}, 'cell_m must be finite and > 0'),
                          ({'material': 'mdf', 'stock_size_m': [0.1, 0.1, -0.01]},
                           'the depth size must be > 0'),
                          ({'material': 'mdf', 'cell_m': True}, r'cell_m must be 1 number')):
        with pytest.raises(ValueError, match=match):
            WorkpieceSpec.from_mapping(values)


def test_material_none_is_no_workpiece_and_a_program_run_has_mdf_by_default() -> None:
    from engraver_ros.core.scenario import load_scenario
    from engraver_ros.core.workpiece import workpiece_spec
    from engraver_ros.paths import config_file

    assert workpiece_spec({}) is None and workpiece_spec({'material': 'none'}) is None
    with pytest.raises(ValueError, match=r'cell_m: given with material none \(no workpiece'):
        workpiece_spec({'material': 'none', 'cell_m': 1e-5})
    program = load_scenario(config_file('program.yaml')).workpiece_spec
    assert program is not None and program.material.name == 'mdf'
    assert program.stock_size_m == (0.48, 0.37, 0.02)
    assert load_scenario(config_file('program.yaml'),
                         config_file('no_workpiece.yaml')).workpiece_spec is None
    assert load_scenario(config_file('paper_simulation.yaml')).workpiece_spec is None


def test_the_wide_engraving_on_its_default_stock_touches_tiles_not_the_stock() -> None:
    """Every feed of wide_engraving.ngc below Z0, cut with tool 1 (the 90-degree V-bit) on
    the default 480 x 370 mm stock at 0.02 mm cells: the tiles it allocates stay far
    under 500 MB (the whole map would be 3.5 GB), and the volume is the strokes' length
    times the groove's section, within 1 % (the ends' cones and the corners' overlap)."""
    from engraver_ros.core import MachineParams
    from engraver_ros.core.workpiece import WorkpieceSpec
    from engraver_ros.nc.moves import StraightFeed
    from engraver_ros.nc.run import load_program_run

    machine = MachineParams()
    run = load_program_run({'file': 'wide_engraving.ngc', 'work_offset_m': [0.0, 0.0, -0.5],
                            'settle_s': 0.5}, machine, 1000.0, 'tcp')
    spec = WorkpieceSpec.from_mapping({'material': 'mdf'})
    stock = spec.stock((0.0, 0.0, -0.5))
    zmap = ZMap(stock, spec.cell_m)
    tool = machine.tool_table[1]
    length = 0.0
    for move in run.program.moves:
        if isinstance(move, StraightFeed) and move.start_m[2] == move.end_m[2] < stock.top_z_m:
            zmap.cut(tool, move.start_m, move.end_m)
            length += math.dist(move.start_m, move.end_m)
    depth = stock.top_z_m - min(m.end_m[2] for m in run.program.moves if hasattr(m, 'end_m'))
    assert depth == pytest.approx(0.3 * MM, abs=1e-12)
    full = zmap.shape[0] * zmap.shape[1] * 8
    assert full > 3.5e9 and zmap.touched_bytes < 500e6
    assert zmap.removed_volume_m3() == pytest.approx(length * tool.groove_area_m2(depth),
                                                     rel=0.01)
    print(f'wide_engraving: {zmap.touched_bytes / 1e6:.0f} MB of tiles of '
          f'{full / 1e9:.2f} GB, {length * 1e3:.0f} mm of strokes')
