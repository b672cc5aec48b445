"""The engraving measured against the program: closed-form offsets of a groove (no graph)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engraver_ros.analysis.engraving import (
    compare_surfaces,
    cut_along,
    groove_widths,
    intended_cuts,
    intended_surface,
)
from engraver_ros.core import MachineParams
from engraver_ros.core.workpiece import Stock, ZMap
from engraver_ros.nc.interpreter import parse_program
from engraver_ros.nc.run import machine_interpreter_config
from engraver_ros.nc.spindle import SpindleTimeline

MM = 1e-3
MACHINE = MachineParams()
TOOLS = MACHINE.tool_table  # tool 1: the 90-degree V-bit, 0.2 mm flat
WORK = (0.0, 0.0, -0.5)
STOCK = Stock(min_xy_m=(-10 * MM, -10 * MM), size_m=(20 * MM, 20 * MM, 5 * MM), top_z_m=-0.5)
CELL = 0.02 * MM
#: a straight groove 0.3 mm deep along x from X-5 to X5, and an arc
PROGRAM = parse_program('G21 G90 G17\nT1 M6\nS18000 M3\nG0 X-5 Y0.01 Z1\nG1 Z-0.3 F300\n'
                        'G1 X5 F1200\nG3 X5 Y6.01 I0 J3\nG0 Z1\nM2\n',
                        machine_interpreter_config(MACHINE, WORK, 'head_only'), 'groove.ngc')


def followed(offset: tuple[float, float, float], step_m: float = 0.02 * MM) -> ZMap:
    """The stock cut along the program's straight groove, sampled every ``step_m`` as the
    plant's tip would be, shifted by ``offset`` [m]."""
    timeline = SpindleTimeline(PROGRAM)
    line = next(m.source.line for m in PROGRAM.moves
                if hasattr(m, 'end_m') and m.end_m[0] == pytest.approx(0.005 - WORK[0]))
    xs = np.arange(-5 * MM, 5 * MM + step_m / 2, step_m)
    z = WORK[2] - 0.3 * MM + offset[2]
    tips = [(float(x) + offset[0], 0.01 * MM + offset[1], z) for x in xs]
    zmap = ZMap(STOCK, CELL)
    cut_along(zmap, TOOLS, timeline, tips, [line] * len(tips))
    return zmap


def straight_only() -> ZMap:
    """The intended surface of the straight groove alone (the arc's moves dropped)."""
    from dataclasses import replace

    from engraver_ros.nc.moves import ArcFeed

    moves = tuple(m for m in PROGRAM.moves if not isinstance(m, ArcFeed))
    return intended_surface(replace(PROGRAM, moves=moves), STOCK, CELL, TOOLS)


def test_a_groove_followed_exactly_is_the_intended_one() -> None:
    errors = compare_surfaces(followed((0.0, 0.0, 0.0)), straight_only())
    assert errors.gouge_max_m <= 1e-12 and errors.excess_max_m <= 1e-12
    assert errors.rms_m <= 1e-12
    assert errors.removed_m3 == pytest.approx(errors.intended_removed_m3, rel=1e-9)
    # the section times the length, plus the two ends' half solids of revolution: the
    # cone of radius flat/2 + u at depth 0.3 mm - u, pi * integral of (f/2 + u)^2 du
    half_flat, depth = 0.1 * MM, 0.3 * MM
    ends = math.pi * ((half_flat + depth) ** 3 - half_flat ** 3) / 3.0
    assert errors.intended_removed_m3 == pytest.approx(
        10 * MM * TOOLS[1].groove_area_m2(depth) + ends, rel=2e-3)


def test_a_groove_cut_deeper_gouges_by_that_much() -> None:
    """0.05 mm deeper: the floor is 0.05 mm below the intended one, nothing is left, and
    the volume grows as the V-bit's section A(d) = flat d + d^2."""
    errors = compare_surfaces(followed((0.0, 0.0, -0.05 * MM)), straight_only())
    assert errors.gouge_max_m == pytest.approx(0.05 * MM, abs=1e-12)
    assert errors.excess_max_m <= 1e-12
    tool = TOOLS[1]
    ratio = tool.groove_area_m2(0.35 * MM) / tool.groove_area_m2(0.3 * MM)
    assert errors.removed_m3 / errors.intended_removed_m3 == pytest.approx(ratio, rel=0.01)


def test_a_groove_s_width_is_the_v_bit_s_and_grows_with_the_depth() -> None:
    """Across the straight stroke: the intended width is flat + 2 d tan(45 deg) = 0.8 mm;
    0.05 mm deeper it is 0.1 mm wider, 0.1 mm aside the same; to 0.01 mm."""
    intended = straight_only()
    cuts = [c for c in intended_cuts(PROGRAM, CELL, TOOLS) if c.start[1] == c.end[1]]
    for offset, wider in (((0.0, 0.0, 0.0), 0.0), ((0.0, 0.0, -0.05 * MM), 0.1 * MM),
                          ((0.0, 0.1 * MM, 0.0), 0.0)):
        stations, skipped = groove_widths(followed(offset), intended, cuts)
        assert len(stations) == 19 and skipped == 0  # 9.2 mm clear of the ends, 0.5 mm apart
        for s in stations:
            assert s.intended_m == pytest.approx(0.8 * MM, abs=0.01 * MM)
            assert s.actual_m - s.intended_m == pytest.approx(wider, abs=0.01 * MM)


@pytest.mark.parametrize('angle_deg', [0.0, 30.0, 63.0])
def test_an_oblique_groove_s_width_is_measured_across_it(angle_deg: float) -> None:
    """A straight 0.3 mm groove at an angle to the cells, and one 0.1 mm deeper: the
    widths are the closed form's, 0.8 and 1.0 mm, to 0.01 mm."""
    u = (math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg)))
    ends = [(-6 * MM * u[0], -6 * MM * u[1]), (6 * MM * u[0], 6 * MM * u[1])]
    surfaces = []
    for depth in (0.3 * MM, 0.4 * MM):
        zmap = ZMap(STOCK, CELL)
        a, b = ((x, y, STOCK.top_z_m - depth) for x, y in ends)
        zmap.cut(TOOLS[1], a, b)
        surfaces.append((zmap, a, b))
    (intended, a, b), (deeper, _, _) = surfaces
    from engraver_ros.analysis.engraving import IntendedCut

    stations, _ = groove_widths(deeper, intended, [IntendedCut(6, TOOLS[1], a, b)])
    assert len(stations) >= 20
    for s in stations:
        assert s.intended_m == pytest.approx(0.8 * MM, abs=0.01 * MM)
        assert s.actual_m == pytest.approx(1.0 * MM, abs=0.01 * MM)


def test_a_groove_cut_aside_deviates_by_the_flank_s_rise() -> None:
    """0.1 mm to the side: each 45-degree flank moves by 0.1 mm, so one side is cut
    0.1 mm too deep and the other left 0.1 mm too high; the volume is the same."""
    errors = compare_surfaces(followed((0.0, 0.1 * MM, 0.0)), straight_only())
    assert errors.gouge_max_m == pytest.approx(0.1 * MM, abs=CELL)
    assert errors.excess_max_m == pytest.approx(0.1 * MM, abs=CELL)
    assert errors.removed_m3 == pytest.approx(errors.intended_removed_m3, rel=1e-3)


def test_the_intended_surface_cuts_only_feeds_with_the_spindle_on() -> None:
    """The whole program: the straight groove and the arc (in chords), not the traverses
    above the stock; the arc's groove is its length times the section."""
    whole = intended_surface(PROGRAM, STOCK, CELL, TOOLS)
    straight = straight_only()
    arc = math.pi * 3 * MM  # a half circle of radius 3 mm
    added = whole.removed_volume_m3() - straight.removed_volume_m3()
    assert added == pytest.approx(arc * TOOLS[1].groove_area_m2(0.3 * MM), rel=0.02)
    stopped = parse_program('G21 G90\nT1 M6\nG0 X-5 Z1\nG1 Z-0.3 F300\nG1 X5 F1200\nM2\n',
                            machine_interpreter_config(MACHINE, WORK, 'head_only'))
    assert intended_surface(stopped, STOCK, CELL, TOOLS).tiles == {}  # spindle never on
    with pytest.raises(ValueError, match='not of the same stock and cells'):
        compare_surfaces(whole, ZMap(STOCK, 2 * CELL))
