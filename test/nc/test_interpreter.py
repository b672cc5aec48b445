"""RS-274/NGC interpreter: every word and modal group, arcs in three planes, errors, files."""

from __future__ import annotations

import itertools
import math
import pickle
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from engraver_ros.nc.config import DEFAULT_CONFIG, InterpreterConfig
from engraver_ros.nc.interpreter import load_program, parse_program
from engraver_ros.nc.lexer import ProgramError
from engraver_ros.nc.moves import (
    ArcFeed,
    Dwell,
    Move,
    PathMode,
    Program,
    SpindleChange,
    StraightFeed,
    ToolChange,
    ToolLoad,
    Traverse,
)

PI = math.pi
# Program zero at (0.05, -0.02, -0.4) in base_link; the tip starts at (0.1, 0.2, -0.3), i.e.
# at program (50, 220, 100) mm; H1 is 10 mm long, H2 -2 mm.
CFG = InterpreterConfig(start_m=(0.1, 0.2, -0.3), work_offset_m=(0.05, -0.02, -0.4),
                        tool_offsets_m=(0.01, -0.002), tolerance_m=1e-4)


def run(body: str, config: InterpreterConfig = DEFAULT_CONFIG) -> Program:
    """The program ``body`` followed by M2."""
    return parse_program(body + '\nM2\n', config)


def moves_of(program: Program, kind: type) -> list[Move]:
    return [m for m in program.moves if isinstance(m, kind)]


def only(program: Program, kind: type) -> Move:
    found = moves_of(program, kind)
    assert len(found) == 1, program.moves
    return found[0]


def near(value: tuple[float, ...]) -> object:
    return pytest.approx(value, abs=1e-12)


def fails(body: str, match: str, config: InterpreterConfig = DEFAULT_CONFIG,
          end: str = '\nM2\n') -> ProgramError:
    with pytest.raises(ProgramError, match=match) as info:
        parse_program(body + end, config)
    return info.value


# --- straight moves, offsets, units, distance modes ------------------------------------------

def test_g0_g1_end_points_with_the_work_offset() -> None:
    program = run('G0 X10 Y20 Z5\nG1 X-5 F600', CFG)
    traverse, feed = program.moves
    assert isinstance(traverse, Traverse) and isinstance(feed, StraightFeed)
    assert traverse.start_m == (0.1, 0.2, -0.3) == program.start_m
    assert traverse.end_m == near((0.06, 0.0, -0.395))
    assert feed.start_m == traverse.end_m
    assert feed.end_m == near((0.045, 0.0, -0.395))
    assert feed.feed_m_s == pytest.approx(0.01) and feed.duration_s is None  # 600 mm/min
    assert program.work_offset_m == (0.05, -0.02, -0.4)


def test_default_config_puts_program_zero_at_the_start() -> None:
    program = run('G0 X0 Y0 Z0\nG0 X10 Y-5 Z-1')
    (traverse,) = program.moves
    assert traverse.start_m == (0.0, 0.0, -0.5)
    assert traverse.end_m == near((0.01, -0.005, -0.501))
    assert program.stats['zero_length_moves'] == 1


def test_first_incremental_move_is_relative_to_the_start_point() -> None:
    (traverse,) = run('G91 G0 X1 Z-2', CFG).moves
    assert traverse.end_m == near((0.101, 0.2, -0.302))


def test_tool_length_offsets_apply_to_the_following_moves() -> None:
    program = run('G43 H1\nG0 X0 Y0 Z0\nG43 H2 G1 Z0 F60\nG49\nG0 Z0', CFG)
    kinds = [type(m) for m in program.moves]
    assert kinds == [ToolChange, Traverse, ToolChange, StraightFeed, ToolChange, Traverse]
    first, traverse, second, feed, cancel, last = program.moves
    assert (first.tool, first.offset_m) == (1, 0.01)
    assert traverse.end_m == near((0.05, -0.02, -0.39))
    assert (second.tool, second.offset_m) == (2, -0.002)
    assert feed.end_m == near((0.05, -0.02, -0.402))  # G43 before the motion of its block
    assert feed.feed_m_s == pytest.approx(0.001)
    assert (cancel.tool, cancel.offset_m) == (0, 0.0)
    assert last.end_m == near((0.05, -0.02, -0.4))


def test_tool_offset_change_does_not_move_the_tip() -> None:
    # G43 shifts the program position; an incremental Z0 stays put, Z-1 goes 1 mm down.
    program = run('G43 H1\nG91 G0 Z0\nG0 Z-1', CFG)
    assert program.stats['zero_length_moves'] == 1
    (traverse,) = moves_of(program, Traverse)
    assert traverse.start_m == (0.1, 0.2, -0.3)
    assert traverse.end_m == near((0.1, 0.2, -0.301))


def test_g20_inches_and_inch_per_minute_feed() -> None:
    program = run('G20 G0 X1 Y-2\nF10 G1 X0')
    traverse, feed = program.moves
    assert traverse.end_m == near((0.0254, -0.0508, -0.5))
    assert feed.end_m == near((0.0, -0.0508, -0.5))
    assert feed.feed_m_s == pytest.approx(0.254 / 60.0)


def test_f_in_a_g20_block_is_read_in_the_units_before_it() -> None:
    # LinuxCNC's order of execution: the feed (step 3) before the units (step 12).
    (feed,) = run('G20 F10 G1 X1').moves
    assert feed.feed_m_s == pytest.approx(0.01 / 60.0)
    assert feed.end_m == near((0.0254, 0.0, -0.5))


def test_feed_is_kept_across_a_units_change() -> None:
    first, second = run('F600 G1 X1\nG20 X1').moves
    assert first.feed_m_s == second.feed_m_s == pytest.approx(0.01)
    assert second.end_m == near((0.0254, 0.0, -0.5))


def test_g91_and_g20_mixed() -> None:
    program = run('G91 G0 X10\nG20 X1\nG21 Y5\nG90 G20 X0\nG21 G91 Z-2.5')
    ends = [m.end_m for m in program.moves]
    assert ends == [near((0.01, 0.0, -0.5)), near((0.0354, 0.0, -0.5)),
                    near((0.0354, 0.005, -0.5)), near((0.0, 0.005, -0.5)),
                    near((0.0, 0.005, -0.5025))]
    for before, after in itertools.pairwise(program.moves):
        assert after.start_m == before.end_m


def test_modal_motion_and_axis_words_alone() -> None:
    program = run('G0 X1\nY2\nG1 F60 Z-1\nX0')
    assert [type(m) for m in program.moves] == [Traverse, Traverse, StraightFeed, StraightFeed]
    assert program.moves[1].end_m == near((0.001, 0.002, -0.5))
    assert program.moves[3].end_m == near((0.0, 0.002, -0.501))


def test_g0_g1_without_axis_words_make_no_move() -> None:
    program = run('G1\nG0\nG1 F100\nG80')
    assert program.moves == ()
    assert program.stats['motion_blocks'] == 0


def test_zero_length_moves_are_skipped_and_counted() -> None:
    program = run('G1 X5 F100\nG1 X5\nG91 G0 X0 Y0\nG90 G20 X0.19685039370078738', CFG)
    assert len(program.moves) == 1
    assert program.stats['zero_length_moves'] == 3
    assert program.stats['motion_blocks'] == 4


# --- arcs --------------------------------------------------------------------------------------

def arc_of(body: str, config: InterpreterConfig = DEFAULT_CONFIG) -> ArcFeed:
    arc = only(run('F100\n' + body, config), ArcFeed)
    assert isinstance(arc, ArcFeed)
    return arc


@pytest.mark.parametrize(('code', 'normal', 'angle'), [
    ('G3', (0.0, 0.0, 1.0), PI / 2), ('G2', (0.0, 0.0, -1.0), 3 * PI / 2)])
def test_g17_quarter_circle(code: str, normal: tuple[float, ...], angle: float) -> None:
    arc = arc_of(f'G0 X10 Y0\n{code} X0 Y10 I-10 J0', CFG)
    assert arc.start_m == near((0.06, -0.02, -0.3))
    assert arc.end_m == near((0.05, -0.01, -0.3))
    assert arc.center_m == near((0.05, -0.02, -0.3))
    assert arc.normal == normal
    assert arc.angle_rad == pytest.approx(angle)
    assert arc.radius_m == pytest.approx(0.01)
    assert arc.feed_m_s == pytest.approx(100 / 60000) and arc.duration_s is None


@pytest.mark.parametrize(('end', 'angle'), [
    ('X-10 Y0', PI), ('X0 Y-10', 3 * PI / 2), ('X10 Y0', 2 * PI), ('Y0', 2 * PI)])
def test_g3_half_three_quarter_and_full_circles(end: str, angle: float) -> None:
    arc = arc_of(f'G0 X10 Y0\nG3 {end} I-10')
    assert arc.angle_rad == pytest.approx(angle)
    assert arc.center_m == near((0.0, 0.0, -0.5))


def test_full_circle_with_turns() -> None:
    arc = arc_of('G0 X10 Y0\nG2 X10 Y0 I-10 P2')
    assert arc.angle_rad == pytest.approx(4 * PI)
    assert arc.normal == (0.0, 0.0, -1.0)
    half = arc_of('G0 X10 Y0\nG3 X-10 I-10 P3')
    assert half.angle_rad == pytest.approx(PI + 4 * PI)


@pytest.mark.parametrize(('code', 'normal', 'angle'), [
    ('G3', (0.0, 1.0, 0.0), PI / 2), ('G2', (0.0, -1.0, 0.0), 3 * PI / 2)])
def test_g18_arc_turns_about_y(code: str, normal: tuple[float, ...], angle: float) -> None:
    # Counterclockwise about +Y takes +X to -Z: G3 from X10 Z0 to X0 Z-10 is a quarter.
    arc = arc_of(f'G0 X10 Y3 Z0\nG18 {code} X0 Z-10 I-10 K0')
    assert arc.center_m == near((0.0, 0.003, -0.5))
    assert arc.end_m == near((0.0, 0.003, -0.51))
    assert arc.normal == normal
    assert arc.angle_rad == pytest.approx(angle)


@pytest.mark.parametrize(('code', 'normal', 'angle'), [
    ('G3', (1.0, 0.0, 0.0), PI / 2), ('G2', (-1.0, 0.0, 0.0), 3 * PI / 2)])
def test_g19_arc_turns_about_x(code: str, normal: tuple[float, ...], angle: float) -> None:
    # Counterclockwise about +X takes +Y to +Z.
    arc = arc_of(f'G0 X2 Y10 Z0\nG19 {code} Y0 Z10 J-10 K0', CFG)
    assert arc.center_m == near((0.052, -0.02, -0.4))
    assert arc.end_m == near((0.052, -0.02, -0.39))
    assert arc.normal == normal
    assert arc.angle_rad == pytest.approx(angle)


def test_g90_1_absolute_and_g91_1_incremental_centres() -> None:
    incremental = arc_of('G0 X10 Y10\nG3 X0 Y20 I-10 J0', CFG)
    absolute = arc_of('G0 X10 Y10\nG90.1 G3 X0 Y20 I0 J10', CFG)
    for arc in (incremental, absolute):
        assert arc.center_m == near((0.05, -0.01, -0.3))
        assert arc.angle_rad == pytest.approx(PI / 2)
    # G91 (incremental axes) with G90.1 (absolute centre).
    mixed = arc_of('G0 X10 Y10\nG91 G90.1 G3 X-10 Y10 I0 J10', CFG)
    assert mixed.center_m == absolute.center_m and mixed.end_m == near(absolute.end_m)


def test_g90_1_needs_both_centre_words() -> None:
    err = fails('F100 G0 X10 Y10\nG90.1 G3 X0 Y20 J10', 'G90.1 .*needs both I and J')
    assert (err.line, err.word) == (2, 'G3')


@pytest.mark.parametrize(('code', 'r', 'centre', 'angle'), [
    ('G3', 'R10', (0.0, 0.0), PI / 2), ('G3', 'R-10', (0.01, 0.01), 3 * PI / 2),
    ('G2', 'R10', (0.01, 0.01), PI / 2), ('G2', 'R-10', (0.0, 0.0), 3 * PI / 2)])
def test_g17_r_arcs(code: str, r: str, centre: tuple[float, float], angle: float) -> None:
    arc = arc_of(f'G0 X10 Y0\n{code} X0 Y10 {r}')
    assert arc.center_m == near((*centre, -0.5))
    assert arc.angle_rad == pytest.approx(angle)
    assert arc.radius_m == pytest.approx(0.01)


def test_r_arcs_in_g18_and_g19() -> None:
    # G18: the G3 with centre (0, 0) is a quarter, so G2 R10 takes the other centre.
    arc = arc_of('G0 X10 Z0\nG18 G2 X0 Z-10 R10')
    assert arc.center_m == near((0.01, 0.0, -0.51))
    assert arc.angle_rad == pytest.approx(PI / 2) and arc.normal == (0.0, -1.0, 0.0)
    arc = arc_of('G0 X10 Z0\nG18 G3 X0 Z-10 R10')
    assert arc.center_m == near((0.0, 0.0, -0.5)) and arc.angle_rad == pytest.approx(PI / 2)
    arc = arc_of('G0 Y10 Z0\nG19 G2 Y0 Z10 R10')
    assert arc.center_m == near((0.0, 0.01, -0.49))
    assert arc.angle_rad == pytest.approx(PI / 2) and arc.normal == (-1.0, 0.0, 0.0)
    arc = arc_of('G0 Y10 Z0\nG19 G3 Y0 Z10 R-10')
    assert arc.center_m == near((0.0, 0.01, -0.49)) and arc.angle_rad == pytest.approx(3 * PI / 2)


def test_r_arc_half_circle_and_chord_within_tolerance() -> None:
    arc = arc_of('G0 X0 Y0\nG2 X10 R5')
    assert arc.center_m == near((0.005, 0.0, -0.5)) and arc.angle_rad == pytest.approx(PI)
    # The chord 10 mm exceeds 2|R| = 9.98 mm by 0.02 mm < 0.028 mm: a half circle.
    arc = arc_of('G0 X0 Y0\nG2 X10 R4.99')
    assert arc.center_m == near((0.005, 0.0, -0.5)) and arc.angle_rad == pytest.approx(PI)
    assert arc.radius_m == pytest.approx(0.005)


def test_helix_rises_along_the_normal() -> None:
    arc = arc_of('G0 X10 Y0 Z0\nG3 X10 Y0 Z-2 I-10 P3', CFG)
    assert arc.angle_rad == pytest.approx(6 * PI)
    assert arc.start_m == near((0.06, -0.02, -0.4))
    assert arc.end_m == near((0.06, -0.02, -0.402))
    assert arc.center_m == near((0.05, -0.02, -0.4))  # in the start's plane
    arc = arc_of('G0 X10 Y0 Z0\nG18 G2 X0 Z-10 Y5 I-10')
    assert arc.end_m == near((0.0, 0.005, -0.51)) and arc.center_m == near((0.0, 0.0, -0.5))


def test_arc_radius_tolerance_is_in_mm() -> None:
    arc = arc_of('G0 X10 Y0\nG2 X0 Y-10.02 I-10')  # 0.02 mm
    assert arc.radius_m == pytest.approx(0.01)
    err = fails('F100 G0 X10 Y0\nG2 X0 Y-10.03 I-10', 'differs from radius to the start')
    assert (err.line, err.column, err.word) == (2, 1, 'G2')
    arc_of('G20 G0 X1 Y0\nG2 X0 Y-1.001 I-1')  # 0.0254 mm
    fails('F100 G20 G0 X1 Y0\nG2 X0 Y-1.002 I-1', 'differs')  # 0.0508 mm


def test_arc_under_g93_takes_its_time() -> None:
    arc = arc_of('G0 X10 Y0\nG93 G3 X-10 I-10 F4')
    assert arc.duration_s == pytest.approx(15.0) and arc.feed_m_s is None



def rotated(vector: tuple[float, ...], axis: tuple[float, ...], angle: float) -> list[float]:
    """Rodrigues: ``vector`` turned by ``angle`` counterclockwise about the unit ``axis``."""
    c, s = math.cos(angle), math.sin(angle)
    dot = sum(v * a for v, a in zip(vector, axis, strict=True))
    cross = (axis[1] * vector[2] - axis[2] * vector[1], axis[2] * vector[0] - axis[0] * vector[2],
             axis[0] * vector[1] - axis[1] * vector[0])
    return [v * c + x * s + a * dot * (1 - c) for v, x, a in zip(vector, cross, axis, strict=True)]


@pytest.mark.parametrize('body', [
    'G0 X10 Y0\nG2 X0 Y10 I-10', 'G0 X10 Y0\nG3 X0 Y10 R-10', 'G0 X3 Y4\nG2 X-4 Y3 R5 Z2',
    'G0 X10 Z0\nG18 G3 X0 Z-10 I-10', 'G0 X10 Z0\nG18 G2 X0 Z-10 R10 Y4',
    'G0 X3 Z4\nG18 G2 X-4 Z3 R-5', 'G0 Y10 Z0\nG19 G3 Y0 Z10 J-10 X-1',
    'G0 Y3 Z4\nG19 G2 Y-4 Z3 R5', 'G20 G0 X1 Y0\nG91 G3 X-1 Y1 I-1 P2'])
def test_arc_turned_about_its_normal_reaches_its_end(body: str) -> None:
    # Independent of how the interpreter finds the angle: the start, turned by angle_rad
    # about the normal through the centre, plus the rise along the normal, is the end.
    arc = arc_of(body, CFG)
    radius = [a - c for a, c in zip(arc.start_m, arc.center_m, strict=True)]
    assert math.hypot(*radius) == pytest.approx(arc.radius_m)
    assert sum(r * n for r, n in zip(radius, arc.normal, strict=True)) == pytest.approx(0.0)
    rise = sum((e - a) * n for e, a, n in zip(arc.end_m, arc.start_m, arc.normal, strict=True))
    turned = rotated(radius, arc.normal, arc.angle_rad)
    end = [c + t + rise * n for c, t, n in zip(arc.center_m, turned, arc.normal, strict=True)]
    assert end == pytest.approx(arc.end_m, abs=1e-12)

# --- feed modes, dwell, spindle, path modes ---------------------------------------------------

def test_g93_inverse_time_durations() -> None:
    program = run('G93 G1 X10 F2\nG0 X0\nG1 Y5 F0.5\nG94 F60 G1 X3')
    first, traverse, second, last = program.moves
    assert first.duration_s == pytest.approx(30.0) and first.feed_m_s is None
    assert isinstance(traverse, Traverse)
    assert second.duration_s == pytest.approx(120.0)
    assert last.feed_m_s == pytest.approx(0.001) and last.duration_s is None


def test_g93_needs_f_on_every_feed_block() -> None:
    err = fails('G93 G1 X10 F2\nG1 X20', 'inverse time.*F word')
    assert (err.line, err.column, err.word) == (2, 1, 'G1')
    err = fails('G93 G1 X10 F2\nX20', 'inverse time')
    assert err.word == 'X20'


def test_leaving_g93_leaves_no_feed_rate() -> None:
    fails('F100\nG93 G1 X1 F2\nG94 G1 X2', 'no feed rate')


def test_g4_dwell() -> None:
    program = run('G0 X1\nG4 P1.5\nG4 P0', CFG)
    traverse, dwell, zero = program.moves
    assert isinstance(dwell, Dwell) and dwell.duration_s == 1.5
    assert dwell.position_m == traverse.end_m
    assert zero.duration_s == 0.0


def test_dwell_runs_before_the_motion_of_its_block() -> None:
    dwell, traverse = run('G0 X5 G4 P2').moves
    assert isinstance(dwell, Dwell) and isinstance(traverse, Traverse)
    assert dwell.position_m == (0.0, 0.0, -0.5)


def test_spindle_words() -> None:
    program = run('S1200 M3\nM4\nS600\nM5\nS300')
    changes = [(m.direction, m.speed_rad_s) for m in program.moves]
    assert changes == [('cw', pytest.approx(40 * PI)), ('ccw', pytest.approx(40 * PI)),
                       ('ccw', pytest.approx(20 * PI)), ('off', pytest.approx(20 * PI)),
                       ('off', pytest.approx(10 * PI))]


def test_t_selects_and_m6_loads_a_tool_of_the_table() -> None:
    """T n selects, M6 loads (LinuxCNC's order in a block: S, T, M6, then M3); G43 alone
    takes the loaded tool's offset; T0 M6 unloads; the moves keep their place."""
    config = InterpreterConfig(tool_offsets_m=(0.01, 0.02), tool_numbers=(5, 9))
    program = run('T9\nG0 X1\nM6 T5\nS1000 M3 G43\nG1 X2 F60\nM5\nT0 M6 G49', config)
    kinds = [type(m) for m in program.moves]
    assert kinds == [Traverse, ToolLoad, SpindleChange, ToolChange, StraightFeed,
                     SpindleChange, ToolLoad, ToolChange]
    assert program.moves[1] == ToolLoad(5, program.moves[1].source)  # the block's own T
    assert program.moves[1].source.line == 3
    change = program.moves[3]
    assert (change.tool, change.offset_m) == (5, 0.01)
    assert program.moves[6].tool == 0
    # the same block written in another order runs in the same order
    again = run('M3 G43 S1000 T5 M6', config)
    assert [type(m) for m in again.moves] == [ToolLoad, SpindleChange, ToolChange,
                                              SpindleChange]
    err = fails('S100 M3\nT5 M6', r'M6 with the spindle turning: stop it \(M5\)', config)
    assert (err.line, err.column, err.word) == (2, 4, 'M6')


def test_program_end_stops_the_spindle() -> None:
    program = run('M3 S100 G1 X1 F10')
    start, feed, stop = program.moves
    assert isinstance(start, SpindleChange) and isinstance(feed, StraightFeed)
    assert stop == SpindleChange('off', pytest.approx(100 * PI / 30), stop.source)
    assert stop.source.line == 2


def test_path_control_modes() -> None:
    program = run('G1 X1 F100\nG61 X2\nG61.1 X3\nG64 P0.02 X4\nG20 G64 P0.001 X1\nG21 G64 X5',
                  CFG)
    paths = [m.path for m in program.moves]
    assert paths[0] == PathMode('G64', 1e-4)  # the start state, config.tolerance_m
    assert paths[1] == PathMode('G61', 0.0)
    assert paths[2] == PathMode('G61.1', 0.0)
    assert paths[3].mode == 'G64' and paths[3].tolerance_m == pytest.approx(2e-5)
    assert paths[4].tolerance_m == pytest.approx(2.54e-5)  # P in the block's G20
    assert paths[5] == PathMode('G64', 1e-4)


def test_g40_g54_g17_g21_g90_g94_preamble() -> None:
    program = run('G17 G21 G40 G49 G54 G80 G90 G91.1 G94 G64\nG0 X1')
    assert [type(m) for m in program.moves] == [ToolChange, Traverse]


# --- lines, comments, %, block delete, case ---------------------------------------------------

def test_n_words_comments_and_stats() -> None:
    text = ('N10 G0 X1 (move) ; to x1\n'
            '\n'
            '(a comment line)\n'
            'n20 G1 X2 F100\n'
            'N30 M2\n'
            'this is not read\n')
    program = parse_program(text, file='job.ngc')
    first, second = program.moves
    assert first.source.number == 10 and first.source.line == 1
    assert first.source.text == 'N10 G0 X1 (move) ; to x1' and first.source.file == 'job.ngc'
    assert second.source.number == 20 and second.source.line == 4
    assert program.end_line == 5 and program.file == 'job.ngc' and program.text == text
    stats = program.stats
    assert stats['lines'] == 5 and stats['blocks'] == 4 and stats['comments'] == 3
    assert stats['motion_blocks'] == 2 and stats['moves'] == 2
    assert program.sha256 == parse_program(text).sha256


def test_percent_delimiters() -> None:
    program = parse_program('\n%\nG0 X1\n%\nwhatever follows is ignored $$\n')
    assert program.end_line == 4 and len(program.moves) == 1
    program = parse_program('%\nG0 X1\nM30\nG0 X2\n%\n')
    assert program.end_line == 3 and len(program.moves) == 1


def test_missing_closing_percent() -> None:
    with pytest.raises(ProgramError, match="no M2/M30 and no closing '%'") as info:
        parse_program('%\nG0 X1\n')
    assert info.value.line == 2


def test_percent_line_without_an_opening_one() -> None:
    with pytest.raises(ProgramError, match="closes a program only if one opens it") as info:
        parse_program('G0 X1\n  %\nM2\n')
    assert (info.value.line, info.value.column) == (2, 3)


def test_block_delete_skips_the_block() -> None:
    program = run('/G0 X5\n  / M2\nG0 X1')
    assert len(program.moves) == 1 and program.moves[0].end_m == near((0.001, 0.0, -0.5))
    assert program.stats['deleted_blocks'] == 2
    err = fails('/G0 X1 $', "'\\$' is not a word letter")  # still read for syntax
    assert (err.line, err.column) == (1, 8)


def test_case_whitespace_and_numbers() -> None:
    program = run('g0x1y2\n\tG 0 X 1 . 5  Y-.5 z+2\nG0 X1. Y-0.5 Z.25\r\nG00 X0010')
    ends = [m.end_m for m in program.moves]
    assert ends == [near((0.001, 0.002, -0.5)), near((0.0015, -0.0005, -0.498)),
                    near((0.001, -0.0005, -0.49975)), near((0.01, -0.0005, -0.49975))]


# --- errors -------------------------------------------------------------------------------------

def test_program_error_text_and_pickling() -> None:
    err = ProgramError('a.ngc', 3, 7, 'G5', 'unsupported G code')
    assert str(err) == 'a.ngc:3:7: G5: unsupported G code'
    assert str(ProgramError('a.ngc', 1, 1, '', 'empty program')) == 'a.ngc:1:1: empty program'
    assert isinstance(err, ValueError)
    copy = pickle.loads(pickle.dumps(err))
    assert (copy.file, copy.line, copy.column, copy.word, copy.reason) == \
        ('a.ngc', 3, 7, 'G5', 'unsupported G code')


@pytest.mark.parametrize(('line', 'column', 'word', 'match'), [
    ('G0 G5 X1', 4, 'G5', 'unsupported G code'),
    ('G55 G0 X1', 1, 'G55', 'only the G54'),
    ('G0 X1 M98', 7, 'M98', 'subroutines'),
    ('M8', 1, 'M8', 'coolant'),
    ('G41 D1', 1, 'G41', 'cutter radius compensation'),
    ('G1.25 X1', 1, 'G1.25', 'bad G code'),
    ('G1.5 X1', 1, 'G1.5', 'unsupported G code'),
    ('M3.5', 1, 'M3.5', 'bad M code'),
    ('o100 sub', 1, 'O', 'O-words'),
    ('G0 X#1', 5, '', r'parameters \(#\)'),
    ('G0 X[1+2]', 5, '', r'expressions'),
    ('#1=2', 1, '', 'parameters'),
    ('G0 X1 E5', 7, 'E5', 'E is not an RS-274/NGC word'),
    ('G0 X1 T3', 7, 'T3', r'not in the tool table \(tools 1, 2; T0: none\)'),
    ('T1.5', 1, 'T1.5', 'not in the tool table'),
    ('M6', 1, 'M6', 'M6 with no tool selected'),
    ('G0 X1 & Y2', 7, '', "'&' is not a word letter"),
    ('G0 X1 +5', 7, '', 'a number with no word letter'),
    ('G0 X1.2.3', 4, 'X1.2.', 'bad number'),
    ('G0 X-', 4, 'X', 'bad number after X'),
    ('G0 X Y1', 4, 'X', 'bad number after X'),
    ('G0 X1(c)0', 9, '', 'a number with no word letter'),
    ('G0 X1 (open', 7, '', r"comment '\(' is not closed"),
    ('G0 (a (b) c)', 7, '', 'do not nest'),
    ('G0 / X1', 4, '', "block delete '/' must be the first"),
    ('G0 X1 %', 7, '', "'%' must be alone"),
    ('G0 G1 X1', 4, 'G1', 'G0 and G1 are both in modal group 1'),
    ('G20 G21', 5, 'G21', 'modal group 6'),
    ('M3 M5', 4, 'M5', 'modal group 7'),
    ('G0 X1 X2', 7, 'X2', 'a second X word'),
    ('G1 F10 F20 X1', 8, 'F20', 'a second F word'),
    ('X1', 1, 'X1', 'no motion mode in force'),
    ('G80 X1', 5, 'X1', 'G80'),
    ('G0 N5 X1', 4, 'N5', 'the N word must begin'),
    ('N1.5 G0 X1', 1, 'N1.5', 'non-negative integer'),
    ('G1 X1', 1, 'G1', 'no feed rate in force'),
    ('G0 X1 F0', 7, 'F0', 'feed rate must be > 0'),
    ('G0 X1 F-5', 7, 'F-5', 'feed rate must be > 0'),
    ('S-100 M3', 1, 'S-100', 'spindle speed'),
    ('G4', 1, 'G4', 'G4 needs a P word'),
    ('G4 P-1', 4, 'P-1', 'dwell time must be >= 0'),
    ('G4 P1 G64', 4, 'P1', 'P word wanted by both G4 and G64'),
    ('G1 X1 F10 P2', 11, 'P2', 'P word with no G4, G2/G3 or G64'),
    ('G64 P-1', 5, 'P-1', 'tolerance must be >= 0'),
    ('G43', 1, 'G43', r'G43 with no H word uses the loaded tool.s offset, and no tool is '
     r'loaded \(T n M6\)'),
    ('G43 H3', 5, 'H3', r'not in the tool table \(entries H1, H2\)'),
    ('G43 H0', 5, 'H0', 'not in the tool table'),
    ('G43 H1.5', 5, 'H1.5', 'not in the tool table'),
    ('G0 X1 H1', 7, 'H1', 'H word with no G43'),
    ('G49 H1', 5, 'H1', 'H word with no G43'),
    ('G1 X1 I2 F10', 7, 'I2', 'I word with no G2 or G3'),
    ('G0 X1 R2', 7, 'R2', 'R word with no G2 or G3'),
    ('G0 X1 A5', 7, 'A5', 'this machine has no A axis'),
    ('G0 X1 W5', 7, 'W5', 'this machine has no W axis'),
])
def test_errors_name_line_column_and_word(line: str, column: int, word: str, match: str) -> None:
    config = InterpreterConfig(tool_offsets_m=(0.01, 0.02))
    err = fails('G17\n' + line, match, config)
    assert (err.file, err.line, err.column, err.word) == ('<string>', 2, column, word)
    assert str(err).startswith(f'<string>:2:{column}: ' + (f'{word}: ' if word else ''))


@pytest.mark.parametrize(('body', 'column', 'word', 'match'), [
    ('G2 X10 Y0', 1, 'G2', 'G2 needs a centre: I/J or R'),
    ('G3 X10 I5 R5', 11, 'R5', 'R or I/J/K, not both'),
    ('G2 X10 Y0 I0 J0', 1, 'G2', 'zero radius'),
    ('G2 X20 Y0 R0', 11, 'R0', 'zero radius'),
    ('G2 X10 Y0 R5', 11, 'R5', 'cannot be a full circle'),
    ('G2 X30 Y0 R9.9', 11, 'R9.9', 'radius too small to reach the end'),
    ('G2 Z-1 I-10', 1, 'G2', 'G2 in the XY plane needs an X or Y word'),
    ('G3', 1, 'G3', 'G3 in the XY plane needs an X or Y word'),
    ('G2 X0 Y10 I-10 K1', 16, 'K1', 'K word with an arc in the XY plane'),
    ('G18 G2 X0 Z-10 J1 I-10', 16, 'J1', 'J word with an arc in the XZ plane'),
    ('G2 X10 Y0 I-10 P0', 16, 'P0', 'positive integer'),
    ('G2 X10 Y0 I-10 P1.5', 16, 'P1.5', 'positive integer'),
])
def test_arc_errors(body: str, column: int, word: str, match: str) -> None:
    err = fails('F100 G0 X10 Y0\n' + body, match)
    assert (err.line, err.column, err.word) == (2, column, word)


def test_modal_arc_error_names_the_axis_word() -> None:
    err = fails('F100 G0 X10 Y0\nG2 X0 Y10 I-10\nZ-1', 'needs an X or Y word')
    assert (err.line, err.word) == (3, 'Z-1')


def test_rotary_axes_beyond_a_and_b_are_not_supported() -> None:
    config = InterpreterConfig(axes='XYZABC')
    err = fails('G0 X1 C5', "C moves are not supported by this machine's kinematics", config)
    assert (err.column, err.word) == (7, 'C5')
    fails('G0 C5', 'this machine has no C axis', InterpreterConfig(axes='XYZAB'))
    fails('G0 Z5', 'this machine has no Z axis', InterpreterConfig(axes='XY'))


def test_empty_programs_and_missing_end() -> None:
    for text in ('', '\n  \n', '%\n%\n'):
        with pytest.raises(ProgramError, match='empty program'):
            parse_program(text)
    with pytest.raises(ProgramError, match='program has no M2/M30$') as info:
        parse_program('G0 X1\n(the end)\n\n')
    assert (info.value.line, info.value.word) == (2, '')
    with pytest.raises(ProgramError, match='no M2/M30'):
        parse_program('/M2\n')


def test_first_error_wins_and_the_file_is_named() -> None:
    with pytest.raises(ProgramError, match='G5') as info:
        parse_program('G0 X1\nG5\nG6\nM2\n', file='part.ngc')
    assert str(info.value).startswith('part.ngc:2:1: G5: ')


def test_config_is_checked() -> None:
    with pytest.raises(ValueError, match='axes'):
        InterpreterConfig(axes='XYQ')
    with pytest.raises(ValueError, match='tolerance_m'):
        InterpreterConfig(tolerance_m=-1.0)
    with pytest.raises(ValueError, match='start_m'):
        InterpreterConfig(start_m=(0.0, math.nan, 0.0))


# --- a property and files -----------------------------------------------------------------------

increments = st.lists(st.tuples(*[st.integers(-200_000, 200_000)] * 3), min_size=1, max_size=25)


@settings(max_examples=60, deadline=None)
@given(steps=increments, inch=st.booleans())
def test_incremental_moves_end_at_the_sum_of_the_increments(
        steps: list[tuple[int, int, int]], inch: bool) -> None:
    unit_m = 0.0254 if inch else 0.001
    lines = ['G20' if inch else 'G21', 'G91 F1000']
    for dx, dy, dz in steps:
        lines.append(f'G1 X{dx / 1000:.3f} Y{dy / 1000:.3f} Z{dz / 1000:.3f}')
    program = parse_program('\n'.join(lines) + '\nM2\n', CFG)
    expected = [s + sum(step[k] for step in steps) / 1000 * unit_m
                for k, s in enumerate(CFG.start_m)]
    feeds = program.moves
    if feeds:
        assert feeds[-1].end_m == pytest.approx(expected, abs=1e-9)
        assert feeds[0].start_m == CFG.start_m
        for before, after in itertools.pairwise(feeds):
            assert after.start_m == before.end_m
    assert len(feeds) + program.stats['zero_length_moves'] == len(steps)


def test_load_program_reads_the_file_as_is(tmp_path: Path) -> None:
    path = tmp_path / 'part.ngc'
    path.write_bytes(b'G0 X1\r\nG1 X2 F100 (\xc2\xb5m)\r\nM2\r\n')
    program = load_program(path, CFG)
    assert program.file == str(path) and program.text.endswith('M2\r\n')
    assert program.moves[1].source.text == 'G1 X2 F100 (µm)'
    assert program.moves[1].source.file == str(path) and program.end_line == 3


def test_load_program_missing_or_unreadable_file(tmp_path: Path) -> None:
    missing = tmp_path / 'nope.ngc'
    with pytest.raises(ProgramError, match='cannot read the program') as info:
        load_program(str(missing))
    assert (info.value.file, info.value.line) == (str(missing), 0)
    assert isinstance(info.value.__cause__, FileNotFoundError)
    with pytest.raises(ProgramError, match='cannot read') as info:
        load_program(tmp_path)  # a directory
    assert isinstance(info.value.__cause__, OSError)
    binary = tmp_path / 'binary.ngc'
    binary.write_bytes(b'G0 X1\n\xff\xfe\nM2\n')
    with pytest.raises(ProgramError, match='not UTF-8'):
        load_program(binary)
