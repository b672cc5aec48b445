"""5-axis part programs (A/B words) and tcp planning, against truths computed here.

Truths: the degrees-to-radians conversion and modal arithmetic of the words; the head_only
plans of the shipped programs as the planner made them before tcp existed (SHA-256 of
their 1 ms samples, computed at commit a741f7a); finite differences of tool_sample's
tilts; every joint's rate and acceleration at every 1 ms sample through
MachineKinematics('tcp').joint_motion_of_tool (not the planner's bounds); the chamfer's
normal from its own geometry (a plane tilted 20 deg about X).
"""

from __future__ import annotations

import hashlib
import math
import random
from glob import glob
from pathlib import Path

import numpy as np
import pytest

from engraver_ros.core.kinematics import Kinematics
from engraver_ros.core.machine_kinematics import MachineKinematics
from engraver_ros.core.params import MachineParams
from engraver_ros.nc.config import InterpreterConfig
from engraver_ros.nc.engrave import chamfer_program, wide_program
from engraver_ros.nc.geometry import Arc, Line, Still
from engraver_ros.nc.interpreter import load_program, parse_program
from engraver_ros.nc.lexer import ProgramError
from engraver_ros.nc.moves import ArcFeed, StraightFeed, Traverse
from engraver_ros.nc.planner import PlannedPath, plan_program
from engraver_ros.nc.profile import PlanError
from engraver_ros.nc.report import format_report, plan_report, sample_plan
from engraver_ros.nc.run import load_program_run

ROOT = Path(__file__).resolve().parents[2]
PROGRAMS = ROOT / 'config' / 'programs'
MACHINE = MachineParams()
KIN = Kinematics(MACHINE)
START = tuple(float(x) for x in KIN.pose_to_tip(KIN.home_pose()))
XYZ = InterpreterConfig(start_m=START, tool_offsets_m=MACHINE.tool_length_offsets_m,  # type: ignore[arg-type]
                        tolerance_m=MACHINE.path_tolerance_m)
XYZAB = InterpreterConfig(start_m=START, tool_offsets_m=MACHINE.tool_length_offsets_m,  # type: ignore[arg-type]
                          tolerance_m=MACHINE.path_tolerance_m, axes='XYZAB',
                          tilt_max_rad=MACHINE.tilt_max_rad)
DEG = math.pi / 180.0
RATIO = 1.0 + 1e-9
VEL_MAX = np.array([MACHINE.gantry_x_velocity_max_m_s, MACHINE.gantry_y_velocity_max_m_s]
                   + [MACHINE.rod_velocity_max_m_s] * 3)
ACC_MAX = np.array([MACHINE.gantry_x_acceleration_max_m_s2,
                    MACHINE.gantry_y_acceleration_max_m_s2]
                   + [MACHINE.rod_acceleration_max_m_s2] * 3)


def parse(body: str, config: InterpreterConfig = XYZAB):
    return parse_program(body + '\nM2\n', config, 'test.ngc')


def tcp_plan(body: str) -> PlannedPath:
    return plan_program(parse(body), MACHINE, 1e-3, 'tcp')


# -- the interpreter ------------------------------------------------------------------------

def test_a_b_words_absolute_in_degrees() -> None:
    prog = parse('G21 G90 F600\nG1 X1 A10 B-5\nG1 X2\nG20 G1 A2.5')
    first, second, third = prog.moves
    assert first.start_tilt_rad == (0.0, 0.0)
    assert first.end_tilt_rad == (10.0 * DEG, -5.0 * DEG)
    assert second.start_tilt_rad == second.end_tilt_rad == (10.0 * DEG, -5.0 * DEG)  # modal
    # inches change the lengths, not the degrees
    assert third.end_tilt_rad == (2.5 * DEG, -5.0 * DEG)
    assert third.end_m == second.end_m


def test_a_b_words_incremental() -> None:
    prog = parse('G91 F600\nG1 X1 A5\nG1 A5 B2\nG1 B-3 X1\nG90 G1 A0')
    tilts = [m.end_tilt_rad for m in prog.moves]
    assert tilts[0] == (5.0 * DEG, 0.0)
    assert tilts[1] == (5.0 * DEG + 5.0 * DEG, 2.0 * DEG)
    assert tilts[2] == (5.0 * DEG + 5.0 * DEG, 2.0 * DEG - 3.0 * DEG)
    assert tilts[3] == (0.0, 2.0 * DEG - 3.0 * DEG)
    for before, after in zip(prog.moves, prog.moves[1:], strict=False):
        assert after.start_tilt_rad == before.end_tilt_rad


def test_a_b_refused_on_an_xyz_machine() -> None:
    for word, column in (('A5', 7), ('B-2', 7)):
        with pytest.raises(ProgramError, match=r'this machine has no [AB] axis \(axes XYZ\)'
                           ) as info:
            parse('G0 X1 ' + word, XYZ)
        assert (info.value.line, info.value.column, info.value.word) == (1, column, word)


def test_tilt_beyond_the_limit_names_line_and_word() -> None:
    limit_deg = MACHINE.tilt_max_rad / DEG
    with pytest.raises(ProgramError, match=r"beyond the machine's tilt limit") as info:
        parse('G0 X1\nG0 A31')
    assert (info.value.line, info.value.word) == (2, 'A31')
    assert f'{limit_deg:.6g}' in str(info.value)
    with pytest.raises(ProgramError, match='B .*beyond') as info:  # incremental: 20 + 20
        parse('G91 G0 B20\nG0 B20')
    assert (info.value.line, info.value.word) == (2, 'B20')
    parse(f'G0 A{limit_deg - 1e-6:.7f} B-{limit_deg - 1e-6:.7f}')  # within: accepted


def test_pure_rotary_feed_is_degrees_per_minute_and_g93_a_time() -> None:
    prog = parse('G21 F90\nG1 A10\nG93 G1 B3 F4\nG94 G20 F120\nG1 A0')
    rot, timed, back = prog.moves
    assert isinstance(rot, StraightFeed) and rot.start_m == rot.end_m
    assert rot.feed_m_s is None and rot.duration_s is None
    assert rot.feed_rad_s == 90.0 * DEG / 60.0
    assert timed.duration_s == 60.0 / 4.0 and timed.feed_rad_s is None
    assert back.feed_rad_s == 120.0 * DEG / 60.0  # G20 does not scale degrees
    path = plan_program(prog, MACHINE, 1e-3, 'tcp')
    kinds = [type(sg.prim) for sg in path.segments]
    assert kinds == [Still, Still, Still]
    # the pure rotary G1 at 90 deg/min: 10 deg take at least 10 / 90 min
    assert path.segments[0].feed == 90.0 * DEG / 60.0
    assert path.duration_s >= 10.0 / 90.0 * 60.0 + 60.0 / 4.0 + 10.0 / 120.0 * 60.0


def test_tilting_arc_and_tool_offset_with_tilt() -> None:
    prog = parse('G21 F600\nG3 X10 Y10 I5 J5 A10')
    arc = prog.moves[0]
    assert isinstance(arc, ArcFeed) and arc.end_tilt_rad == (10.0 * DEG, 0.0)
    with pytest.raises(ProgramError, match='tool length offset') as info:
        parse('G43 H2\nG1 X1 A5 F600')
    assert info.value.line == 2


# -- the planner ------------------------------------------------------------------------------

#: SHA-256 of the 1 ms samples (position, velocity, acceleration) of the shipped programs
#: planned with MachineParams() and the default work offset, computed at commit a741f7a
#: (before tcp planning): head_only plans must not change by a bit. (A change of the
#: machine's default limits changes them too.)
HEAD_ONLY_DIGESTS = {
    'paper_circle.ngc': (7.65099693415001,
                         'ede675f710697689b45b833a0aef799db8332770e395c636e56ebce36e6a3cda'),
    'rounded_rectangle.ngc': (40.5175679613745,
                              '09f1953756bade6144370bb6dbc8919a1693309920f826a230f017a7639b3b84'),
    'engraving_text.ngc': (40.46684963409767,
                           '25917c7dba7d04d4d814f1362482278a5d3eca58a8d673f269f4b8083cb860d3'),
}


@pytest.mark.parametrize('name', sorted(HEAD_ONLY_DIGESTS))
def test_head_only_plans_unchanged_bit_for_bit(name: str) -> None:
    prog = load_program(PROGRAMS / name, XYZ)
    duration, digest = HEAD_ONLY_DIGESTS[name]
    for path in (plan_program(prog, MACHINE, 1e-3), plan_program(prog, MACHINE, 1e-3,
                                                                  'head_only')):
        assert path.duration_s == duration
        h = hashlib.sha256()
        for t in (np.arange(round(path.duration_s * 1000) + 2) * 1e-3).tolist():
            s = path.sample(t)
            h.update(np.concatenate((s.position, s.velocity, s.acceleration)).tobytes())
        assert h.hexdigest() == digest
        tool = path.tool_sample(1.0)
        assert tool.alpha is None and tool.beta is None and tool.tilt_rates is None


def test_head_only_refuses_a_tilting_program() -> None:
    prog = parse('G1 X1 F600\nG1 X2 A5')
    with pytest.raises(PlanError, match=r'test.ngc:2: .*head_only.*plan it in tcp'):
        plan_program(prog, MACHINE)
    with pytest.raises(ValueError, match='mode'):
        plan_program(prog, MACHINE, 1e-3, 'tcp5')


def test_tcp_without_a_b_keeps_the_tool_exactly_vertical() -> None:
    path = tcp_plan('G21 G64 P0.02 F1200\nG1 X20 Y10\nG1 X-10\nG2 X0 Y0 R20\nG0 Z3')
    for t in np.linspace(-0.1, path.duration_s + 0.1, 301).tolist():
        tool = path.tool_sample(t)
        ref = path.sample(t)
        assert tool.alpha == 0.0 and tool.beta == 0.0
        assert not np.any(tool.tilt_rates) and not np.any(tool.tilt_accelerations)
        assert np.array_equal(tool.tip, ref.position)


def _tilt_fd_check(path: PlannedPath, times: np.ndarray) -> int:
    """tool_sample's tilt rates and accelerations against central differences of its
    tilts and rates (h = 1e-5 s) away from the pieces' and segments' boundaries; the
    tip parts equal sample()'s. Returns the number of times checked."""
    h = 1e-5
    checked = 0
    for t in times.tolist():
        ref = path.sample(t)
        tool = path.tool_sample(t)
        assert np.array_equal(tool.tip, ref.position)
        assert np.array_equal(tool.tip_velocity, ref.velocity)
        assert np.array_equal(tool.tip_acceleration, ref.acceleration)
        k = path._piece_at(t)
        if path._piece_at(t - h) != k or path._piece_at(t + h) != k:
            continue
        lo, hi = path.tool_sample(t - h), path.tool_sample(t + h)
        tilt = np.array([tool.alpha, tool.beta])
        tilts = np.array([[lo.alpha, lo.beta], [hi.alpha, hi.beta]])
        fd_rate = (tilts[1] - tilts[0]) / (2 * h)
        fd_acc = (hi.tilt_rates - lo.tilt_rates) / (2 * h)
        # the FD errors: h^2/6 |tilt'''| (tilt''' = dtilt/ds * jerk) and round-off of
        # the tilts (1e-16 / h)
        dtilt = np.abs(path.segments[path._pieces[k].primitive].dtilt)
        jerk = path.segments[path._pieces[k].primitive].jerk
        tol_rate = h * h / 6 * dtilt * jerk + 4e-16 * (1 + np.abs(tilt)) / h
        tol_acc = h * dtilt * jerk + 4e-16 * (1 + np.abs(tool.tilt_rates)) / h
        assert np.all(np.abs(tool.tilt_rates - fd_rate) <= tol_rate)
        assert np.all(np.abs(tool.tilt_accelerations - fd_acc) <= tol_acc)
        checked += 1
    return checked


def test_tool_sample_tilt_rates_are_the_derivatives_of_its_tilts() -> None:
    path = tcp_plan('G21 G64 P0.02 F1200\nG1 X10 A10\nG1 X20 Y5 A15 B-5\nG1 A0 F600\n'
                    'G3 X30 Y5 I5 B10 F900\nG0 X0 Y0 A-5 B0\nG0 A0')
    times = np.random.default_rng(7).uniform(0.0, path.duration_s, 400)
    assert _tilt_fd_check(path, times) > 300
    # the tilts are linear in the path parameter within a move: at its end the program's
    end = path.tool_sample(path.duration_s + 1.0)
    assert (end.alpha, end.beta) == (0.0, 0.0)


def _joint_ratios(path: PlannedPath) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Every joint's largest |rate| / limit and |acceleration| / limit at the 1 ms
    samples, through MachineKinematics('tcp').joint_motion_of_tool; the first samples
    outside the workspace (its messages)."""
    kin = MachineKinematics(MACHINE, 'tcp')
    rate = np.zeros(5)
    acc = np.zeros(5)
    errors: list[str] = []
    for t in (np.arange(math.floor(path.duration_s * 1000) + 1) * 1e-3).tolist():
        s = path.tool_sample(t)
        try:
            _, qd, qdd = kin.joint_motion_of_tool(s.tip, s.tip_velocity, s.tip_acceleration,
                                                  s.alpha, s.beta, s.tilt_rates,
                                                  s.tilt_accelerations)
        except ValueError as err:
            errors.append(f'{t}: {err}')
            continue
        rate = np.maximum(rate, np.abs(qd) / VEL_MAX)
        acc = np.maximum(acc, np.abs(qdd) / ACC_MAX)
    return rate, acc, errors[:3]


def test_tcp_every_joint_within_its_limits_on_a_tilting_program() -> None:
    path = tcp_plan('G21 G64 P0.02 F3000\nG1 X40 Y10 A10\nG1 X80 Y-30 A-10 B15\nG1 B-15\n'
                    'G0 X-60 Y40 A0 B0\nG2 X-20 Y40 I20 A20 F2400\nG1 X0 Y0 A0 B0')
    rate, acc, errors = _joint_ratios(path)
    assert not errors
    assert np.all(rate <= RATIO) and np.all(acc <= RATIO), (rate, acc)
    assert max(rate.max(), acc.max()) > 0.5  # the limits shape this motion


def _random_program(rng: random.Random) -> str:
    """G0/G1/G2/G3 and pure rotary blocks with random tilts (|A|, |B| <= 25 deg) within
    60 mm of X0 Y0, random feeds and G64 tolerances."""
    lines = [f'G21 G90 G64 P{rng.choice([0.0, 0.01, 0.05, 0.2]):.3f}']
    for _ in range(rng.randint(2, 6)):
        kind = rng.choice(['G0', 'G1', 'G1', 'G2', 'G3', 'rotary'])
        x, y, z = rng.uniform(-60, 60), rng.uniform(-60, 60), rng.uniform(-5, 5)
        tilt = ''
        if rng.random() < 0.7:
            tilt += f' A{rng.uniform(-25, 25):.3f}'
        if rng.random() < 0.5:
            tilt += f' B{rng.uniform(-25, 25):.3f}'
        feed = rng.choice([300, 1200, 3000, 6000, 15000])
        if kind == 'rotary':
            lines.append(f'G1{tilt or " A0"} F{rng.choice([90, 900, 3000])}')
        elif kind in ('G2', 'G3'):
            lines.append(f'{kind} X{x:.3f} Y{y:.3f} R{rng.uniform(64, 100):.3f}{tilt} F{feed}')
        else:
            lines.append(f'{kind} X{x:.3f} Y{y:.3f} Z{z:.3f}{tilt} F{feed}')
    return '\n'.join(lines)


def test_tcp_random_tilting_programs_stay_within_every_joint_limit() -> None:
    rng = random.Random(20261216)
    planned = refused = 0
    while planned < 6:
        try:
            path = tcp_plan(_random_program(rng))
        except PlanError as err:  # tilts that take the gantry or the head outside
            assert 'leaves the gantry travel' in str(err) or 'head workspace' in str(err)
            refused += 1
            continue
        rate, acc, errors = _joint_ratios(path)
        assert not errors
        assert np.all(rate <= RATIO) and np.all(acc <= RATIO), (rate, acc)
        planned += 1
    assert refused < 20


def test_tcp_kept_corners_where_the_tilts_change_blends_where_they_do_not() -> None:
    path = tcp_plan('G21 G64 P0.05 F1200\nG1 X10\nG1 X10 Y10 A10\nG1 X0 Y10\nG1 X0 Y20')
    lines = [type(sg.prim).__name__ for sg in path.segments]
    # X10 -> (tilting) Y10: kept; (tilting) -> X0 Y10: kept; X0 Y10 -> X0 Y20 blended
    assert lines == ['Line', 'Line', 'Line', 'Arc', 'Line']
    corner = np.array(path.program.moves[0].end_m)
    assert np.array_equal(np.array(path.segments[0].prim.end), corner)
    assert isinstance(path.segments[3].prim, Arc)


def test_tcp_workspace_errors_name_the_block_and_which_limit() -> None:
    with pytest.raises(PlanError, match=r'test.ngc:2: the path leaves the gantry travel '
                                        r'\(tcp\).*gantry_x'):
        tcp_plan('G21 G0 X100\nG1 X300 F3000')
    with pytest.raises(PlanError, match=r'test.ngc:3: the path leaves the head workspace '
                                        r'\(tcp\).*rod'):
        tcp_plan('G21 G0 X10\nG0 Z1\nG1 Z150 F3000')


# -- the shipped 5-axis and wide programs -------------------------------------------------------

def test_setup_installs_the_new_programs() -> None:
    names = {Path(p).name for p in glob(str(PROGRAMS / '*.ngc'))}
    assert {'chamfer_lettering.ngc', 'wide_engraving.ngc'} <= names
    assert "glob('config/programs/*.ngc')" in (ROOT / 'setup.py').read_text()


def test_shipped_programs_are_the_generators_output() -> None:
    assert (PROGRAMS / 'chamfer_lettering.ngc').read_text() == chamfer_program()
    assert (PROGRAMS / 'wide_engraving.ngc').read_text() == wide_program()


@pytest.fixture(scope='module')
def chamfer() -> PlannedPath:
    return plan_program(load_program(PROGRAMS / 'chamfer_lettering.ngc', XYZAB), MACHINE,
                        1e-3, 'tcp')


def test_chamfer_lettering_tool_axis_is_the_chamfer_normal(chamfer: PlannedPath) -> None:
    theta = 20.0 * DEG
    # the chamfer: the XY plane turned by theta about X; its normal Rx(theta) ez
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(theta), -math.sin(theta)],
                   [0.0, math.sin(theta), math.cos(theta)]])
    normal = rx @ np.array([0.0, 0.0, 1.0])
    origin = np.array([0.0, 0.015, -0.5])  # X0 Y15 Z0 in base_link
    cuts = [i for i, m in enumerate(chamfer.program.moves)
            if isinstance(m, StraightFeed) and m.feed_m_s == pytest.approx(0.02)]
    assert len(cuts) > 40  # the lettering's G1 blocks at F1200
    lines = {chamfer.program.moves[i].source.line for i in cuts}
    checked = 0
    for t in np.arange(0.0, chamfer.duration_s, 0.01).tolist():
        if chamfer.line_at(t) not in lines:
            continue
        s = chamfer.tool_sample(t)
        axis = MachineKinematics.tool_axis(s.alpha, s.beta)
        assert np.allclose(axis, normal, rtol=0.0, atol=1e-15)
        k = chamfer.path_state(t)[0]
        if type(chamfer.segments[k].prim) is not Line:
            continue  # a corner blend (into the lift) leaves the plane by design
        # the tip 0.3 mm deep below the chamfer, within the program's 4-decimal numbers
        # (each coordinate within 5e-8 m: |error . n| <= sqrt(3) 5e-8 m)
        depth = float(np.dot(np.asarray(s.tip) - origin, normal))
        assert abs(depth + 0.0003) <= math.sqrt(3.0) * 5e-8 + 1e-15
        checked += 1
    assert checked > 500


def test_chamfer_lettering_plans_in_tcp_within_every_limit(chamfer: PlannedPath) -> None:
    rate, acc, errors = _joint_ratios(chamfer)
    assert not errors
    assert np.all(rate <= RATIO) and np.all(acc <= RATIO), (rate, acc)
    with pytest.raises(ProgramError, match='no A axis'):
        load_program(PROGRAMS / 'chamfer_lettering.ngc', XYZ)


def test_wide_engraving_refused_head_only_planned_tcp() -> None:
    prog = load_program(PROGRAMS / 'wide_engraving.ngc', XYZ)
    with pytest.raises(PlanError, match=r'wide_engraving.ngc:\d+: the path leaves the '
                                        r'workspace'):
        plan_program(prog, MACHINE)
    path = plan_program(prog, MACHINE, 1e-3, 'tcp')
    rate, acc, errors = _joint_ratios(path)
    assert not errors
    assert np.all(rate <= RATIO) and np.all(acc <= RATIO), (rate, acc)
    # it spans more than the head's reach: a corner further than the head reaches at Z0
    corners = np.array([m.end_m for m in prog.moves if isinstance(m, (StraightFeed,
                                                                         Traverse))])
    reach = np.hypot(corners[:, 0], corners[:, 1])
    poses = KIN.poses_of_tips(corners[np.argsort(reach)[-1:]])
    assert KIN.workspace_violations(poses).all()


def test_report_in_tcp_prints_the_gantry_and_the_tilts() -> None:
    run = load_program_run({'file': str(PROGRAMS / 'chamfer_lettering.ngc')}, MACHINE,
                           1000.0, 'tcp')
    smp = sample_plan(run, MACHINE, 1000.0)
    rep = plan_report(run, MACHINE, 1000.0, smp)
    assert rep['kinematics'] == 'tcp'
    assert rep['limit_ratio_max'] <= 1.0
    for name in ('gantry_x', 'gantry_y'):
        g = rep['gantry'][name]
        assert g['velocity']['ratio'] <= 1.0 and g['acceleration']['ratio'] <= 1.0
        lo, hi = g['travel_m']
        assert lo <= g['position_min_m'] <= g['position_max_m'] <= hi
    assert rep['tilts']['alpha']['max_rad'] == 20.0 * DEG
    assert rep['tilts']['beta']['max_rad'] == 0.0
    text = format_report(rep)
    assert 'gantry_x velocity [mm/s]' in text and 'tilt alpha: 0.000 .. 20.000 deg' in text
    # the gantry columns are the joint motion of the tool samples
    kin = MachineKinematics(MACHINE, 'tcp')
    for i in (0, len(smp.time_s) // 3, len(smp.time_s) // 2):
        s = run.path.tool_sample(float(smp.time_s[i]))
        q, qd, _ = kin.joint_motion_of_tool(s.tip, s.tip_velocity, s.tip_acceleration,
                                            s.alpha, s.beta, s.tilt_rates,
                                            s.tilt_accelerations)
        assert smp.gantry_m is not None and smp.gantry_velocity_m_s is not None
        assert np.allclose(smp.gantry_m[i], q[:2], rtol=0.0, atol=1e-15)
        assert np.allclose(smp.gantry_velocity_m_s[i], qd[:2], rtol=0.0, atol=1e-15)
    head = load_program_run({'file': str(PROGRAMS / 'paper_circle.ngc')}, MACHINE, 1000.0)
    assert 'kinematics' not in plan_report(head, MACHINE, 1000.0)


def test_report_of_pure_rotary_feeds(tmp_path: Path) -> None:
    prog = tmp_path / 'rotary.ngc'
    prog.write_text('G21 F600\nG1 X10\nG1 A10 F900\nG93 G1 B-5 F30\nG94 G1 X0 A0 B0 F600\n'
                    'M2\n')
    run = load_program_run({'file': str(prog)}, MACHINE, 1000.0, 'tcp')
    smp = sample_plan(run, MACHINE, 1000.0)
    rep = plan_report(run, MACHINE, 1000.0, smp)
    assert rep['limit_ratio_max'] <= 1.0
    assert rep['path_length_m'] == pytest.approx(0.02, abs=1e-12)  # the tip's, not the tilts'
    rotary = np.isin(smp.line, [3, 4])
    assert np.all(smp.feed_m_s[rotary] == 0.0)
    assert np.all(smp.velocity_m_s[rotary] == 0.0)
    # G93 F30: the B move takes at least 2 s; 10 deg at 900 deg/min at least 2/3 s
    assert run.path.duration_s >= 2.0 + 10.0 / 900.0 * 60.0
    # the lowest sampled beta: within the last sample period of the B move's S-curve,
    # which ends at rest in speed and acceleration (at most J dt^3 / 6 of path from it)
    seg = next(sg for sg in run.path.segments if run.program.moves[sg.move].source.line == 4)
    gap = seg.jerk * 1e-9 / 6.0 * abs(seg.dtilt[1])
    assert -5.0 * DEG - 1e-15 <= rep['tilts']['beta']['min_rad'] <= -5.0 * DEG + gap
