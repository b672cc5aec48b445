"""The look-ahead planner (engraver_ros.nc.planner) against truths computed here.

The S-curve's closed form, finite differences of the samples, distances of the samples to
the programmed lines and arcs (a helper below, from the canonical moves), every limit at
every 1 ms sample (path speed and acceleration, each rod's rate and acceleration through
the inverse kinematics of the sampled tip motion), exact stops, dwells, the workspace
check, and re-timing (feed override, hold, resume) at random times.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engraver_ros.core.kinematics import Kinematics
from engraver_ros.core.params import MachineParams
from engraver_ros.nc.config import InterpreterConfig
from engraver_ros.nc.interpreter import parse_program
from engraver_ros.nc.moves import ArcFeed, StraightFeed, Traverse
from engraver_ros.nc.planner import plan_program
from engraver_ros.nc.profile import PlanError

MACHINE = MachineParams()
#: The same machine with rods that never bind: only the path limits shape the motion.
FREE_RODS = dataclasses.replace(MACHINE, rod_velocity_max_m_s=10.0,
                                rod_acceleration_max_m_s2=100.0)
#: Rods that bind before the path limits do (the random programs use both machines).
TIGHT_RODS = dataclasses.replace(MACHINE, rod_velocity_max_m_s=0.04,
                                 rod_acceleration_max_m_s2=0.5)
KIN = Kinematics(MACHINE)
WORK_OFFSET = (0.0, 0.0, -0.5)
DT = 1.0e-3
FILE = 'test.ngc'
RATIO = 1.0 + 1e-9


def program_of(text: str, machine: MachineParams = MACHINE):
    start = tuple(float(x) for x in KIN.pose_to_tip(KIN.home_pose()))
    config = InterpreterConfig(start_m=start, work_offset_m=WORK_OFFSET,  # type: ignore[arg-type]
                               tool_offsets_m=machine.tool_length_offsets_m,
                               tolerance_m=machine.path_tolerance_m)
    return parse_program(text, config, FILE)


def plan(text: str, machine: MachineParams = MACHINE):
    prog = program_of(text, machine)
    return prog, plan_program(prog, machine)


@dataclasses.dataclass
class Samples:
    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    line: np.ndarray


def sample_all(path, t_end: float | None = None, dt: float = DT) -> Samples:
    end = path.duration_s if t_end is None else t_end
    ts = np.arange(0.0, end + 2.5 * dt, dt)
    return _collect(path, [float(t) for t in ts])


def _collect(path, times) -> Samples:
    p, v, a, line = [], [], [], []
    for t in times:
        s = path.sample(t)
        p.append(s.position)
        v.append(s.velocity)
        a.append(s.acceleration)
        line.append(path.line_at(t))
    return Samples(np.array(times), np.array(p), np.array(v), np.array(a), np.array(line))


# -- the limits, at every sample ---------------------------------------------------------

def limit_ratios(s: Samples, machine: MachineParams = MACHINE) -> dict[str, float]:
    """Peak of each quantity over its limit: path speed, path acceleration, each rod's rate
    and acceleration, from the sampled tip motion through the exact inverse kinematics
    (Kinematics.rod_motion_from_tip_values: rod_motion_from_tip on floats, the same
    arithmetic bit for bit, without the argument checks)."""
    kin = Kinematics(machine)
    rates, accs = [], []
    for p, v, a in zip(s.p, s.v, s.a, strict=True):
        _, r, ra = kin.rod_motion_from_tip_values(tuple(p.tolist()), tuple(v.tolist()),
                                                  tuple(a.tolist()))
        rates.append(r)
        accs.append(ra)
    rates_a, accs_a = np.abs(np.array(rates)), np.abs(np.array(accs))
    return {
        'path speed': float(np.max(np.linalg.norm(s.v, axis=1))) / machine.path_velocity_max_m_s,
        'path acceleration': (float(np.max(np.linalg.norm(s.a, axis=1)))
                              / machine.path_acceleration_max_m_s2),
        **{f'rod {i + 1} rate': float(np.max(rates_a[:, i])) / machine.rod_velocity_max_m_s
           for i in range(3)},
        **{f'rod {i + 1} acceleration': (float(np.max(accs_a[:, i]))
                                         / machine.rod_acceleration_max_m_s2)
           for i in range(3)},
    }


def assert_within_limits(s: Samples, machine: MachineParams = MACHINE) -> None:
    ratios = limit_ratios(s, machine)
    over = {k: r for k, r in ratios.items() if r > RATIO}
    assert not over, f'limits exceeded (peak / limit): {over}'


# -- distance to the programmed path -----------------------------------------------------

def _line_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    u = np.clip(((q - a) @ d) / float(d @ d), 0.0, 1.0)
    return np.linalg.norm(q - (a + u[:, None] * d), axis=1)


def _arc_distance(q: np.ndarray, move: ArcFeed) -> np.ndarray:
    """Distance to the programmed (helical) arc: c + r (cos th e1 + sin th e2) + th/Th rise n,
    0 <= th <= Th; the candidates are the in-plane angles of every turn and the ends,
    refined by Newton's method on the squared distance."""
    start, end = np.array(move.start_m), np.array(move.end_m)
    c, n = np.array(move.center_m), np.array(move.normal)
    n = n / np.linalg.norm(n)
    r_vec = start - c
    r = float(np.linalg.norm(r_vec))
    e1 = r_vec / r
    e2 = np.cross(n, e1)
    total = move.angle_rad
    k = float((end - start) @ n) / total
    w = q - c
    x, y, h = w @ e1, w @ e2, w @ n
    phi = np.mod(np.arctan2(y, x), 2.0 * math.pi)
    cands = [np.zeros_like(x), np.full_like(x, total)]
    for turn in range(int(total // (2.0 * math.pi)) + 2):
        cands.append(np.clip(phi + 2.0 * math.pi * turn, 0.0, total))
    best = np.full_like(x, np.inf)
    for th in cands:
        for _ in range(6 if k else 0):
            g = r * (x * np.sin(th) - y * np.cos(th)) - k * (h - k * th)
            gg = r * (x * np.cos(th) + y * np.sin(th)) + k * k
            th = np.clip(th - g / np.where(gg > 0, gg, np.inf), 0.0, total)
        d = np.sqrt((x - r * np.cos(th)) ** 2 + (y - r * np.sin(th)) ** 2 + (h - k * th) ** 2)
        best = np.minimum(best, d)
    return best


def move_distance(q: np.ndarray, move) -> np.ndarray:
    if isinstance(move, ArcFeed):
        return _arc_distance(q, move)
    return _line_distance(q, np.array(move.start_m), np.array(move.end_m))


def motion_moves(prog) -> list:
    return [m for m in prog.moves if isinstance(m, (Traverse, StraightFeed, ArcFeed))]


def end_point(prog) -> np.ndarray:
    moves = motion_moves(prog)
    return np.array(moves[-1].end_m if moves else prog.start_m)


def path_deviation(prog, s: Samples) -> np.ndarray:
    """Each sample's distance to the programmed path near its block, over the tolerance
    in force there: the distance to its block and the blocks either side, minus the
    block's G64 P (0 under G61 and G61.1). Samples before the first move: block 0."""
    moves = motion_moves(prog)
    if not moves:
        return np.linalg.norm(s.p - np.array(prog.start_m), axis=1)
    index = {m.source.line: i for i, m in enumerate(moves)}
    dist = np.array([move_distance(s.p, m) for m in moves])  # (moves, samples)
    block = np.array([index.get(int(line), 0) for line in s.line])
    out = np.empty(len(s.t))
    for j in range(len(s.t)):
        b = block[j]
        near = dist[max(b - 1, 0):b + 2, j]
        mv = moves[b]
        tol = mv.path.tolerance_m if mv.path.mode == 'G64' else 0.0
        out[j] = float(np.min(near)) - tol
    return out


# -- the S-curve's closed form -----------------------------------------------------------

@pytest.mark.parametrize('feed_mm_min', [9000.0, 1200.0])
def test_line_cruises_at_its_feed_and_lasts_the_closed_form(feed_mm_min):
    prog, path = plan(f'G1 X50 F{feed_mm_min:g}\nM2\n', FREE_RODS)
    v = feed_mm_min / 60000.0
    acc, jerk = FREE_RODS.path_acceleration_max_m_s2, FREE_RODS.path_jerk_max_m_s3
    # one ramp from rest to v (and back): trapezoidal acceleration when A is reached
    ramp = v / acc + acc / jerk if v >= acc * acc / jerk else 2.0 * math.sqrt(v / jerk)
    length = 0.05
    # the ramps are symmetric: each covers v * ramp / 2, so the total is L / v + ramp
    assert length > v * ramp
    assert path.duration_s == pytest.approx(length / v + ramp, rel=1e-9, abs=1e-9)
    s = sample_all(path)
    speed = np.linalg.norm(s.v, axis=1)
    cruise = (s.t > ramp + 1e-6) & (s.t < path.duration_s - ramp - 1e-6)
    assert np.all(np.abs(speed[cruise] - v) <= 1e-12)
    assert float(np.max(speed)) == pytest.approx(v, abs=1e-12)
    peak_acc = float(np.max(np.linalg.norm(s.a, axis=1)))
    assert peak_acc <= acc * RATIO
    if v >= acc * acc / jerk:
        assert peak_acc == pytest.approx(acc, rel=1e-6)
    # rest at both ends, on the programmed end points
    end = np.array(motion_moves(prog)[-1].end_m)
    assert np.linalg.norm(path.sample(path.duration_s).position - end) < 1e-12
    assert np.linalg.norm(path.sample(path.duration_s + 1.0).velocity) == 0.0
    assert np.linalg.norm(path.sample(0.0).velocity) == 0.0


# -- derivatives and continuity ----------------------------------------------------------

MIXED = """G21 G90 G17 G64 P0.05
G1 X20 F6000
G1 X20 Y15
G3 X10 Y25 I-10 J0
G1 X-10 Y25 F9000
G2 X-20 Y15 I0 J-10
G1 X-20 Y0 Z-2
G0 X0 Y0 Z5
M2
"""


def test_velocity_and_acceleration_are_the_derivatives_of_the_samples():
    _, path = plan(MIXED)
    rng = np.random.default_rng(1)
    h = 1.0e-6
    times = rng.uniform(0.0, path.duration_s, 400)
    for t in times:
        s0, sp, sm = path.sample(t), path.sample(t + h), path.sample(t - h)
        fwd, bwd = (sp.position - s0.position) / h, (s0.position - sm.position) / h
        err = min(np.linalg.norm(fwd - s0.velocity), np.linalg.norm(bwd - s0.velocity))
        assert err < 2e-5, (t, err)
        fwd, bwd = (sp.velocity - s0.velocity) / h, (s0.velocity - sm.velocity) / h
        err = min(np.linalg.norm(fwd - s0.acceleration), np.linalg.norm(bwd - s0.acceleration))
        assert err < 1e-3, (t, err)


def assert_continuous(s: Samples, machine: MachineParams, acceleration: bool = False
                      ) -> None:
    """No jump between samples: position by at most vmax dt, velocity by at most A dt
    (also across a corner that keeps its point: the planner's corner speed), acceleration
    (when asked: collinear paths, where no curvature steps) by at most J dt."""
    dt = np.diff(s.t)
    dp = np.linalg.norm(np.diff(s.p, axis=0), axis=1)
    assert np.all(dp <= machine.path_velocity_max_m_s * dt * RATIO + 1e-15), float(np.max(dp))
    dv = np.linalg.norm(np.diff(s.v, axis=0), axis=1)
    room = machine.path_acceleration_max_m_s2 * dt * RATIO + 1e-12
    assert np.all(dv <= room), (float(np.max(dv / room)), s.t[int(np.argmax(dv / room))])
    if acceleration:
        da = np.linalg.norm(np.diff(s.a, axis=0), axis=1)
        room = machine.path_jerk_max_m_s3 * dt * RATIO + 1e-9
        assert np.all(da <= room), (float(np.max(da / room)), s.t[int(np.argmax(da / room))])


def test_mixed_program_is_continuous_within_the_limits_and_the_tolerance():
    prog, path = plan(MIXED)
    s = sample_all(path)
    assert_continuous(s, MACHINE)
    assert_within_limits(s)
    dev = path_deviation(prog, s)
    assert float(np.max(dev)) <= 1e-9


# -- corners -----------------------------------------------------------------------------

def test_g64_corner_blend_stays_within_the_tolerance_and_cuts_the_corner():
    tol_mm = 0.05
    prog, path = plan(f'G64 P{tol_mm}\nG1 X20 F3000\nG1 X20 Y20\nM2\n')
    s = sample_all(path)
    corner = np.array(motion_moves(prog)[0].end_m)
    a, b = np.array(motion_moves(prog)[0].start_m), np.array(motion_moves(prog)[1].end_m)
    dist = np.minimum(_line_distance(s.p, a, corner), _line_distance(s.p, corner, b))
    assert float(np.max(dist)) <= tol_mm * 1e-3 + 1e-9
    near = np.linalg.norm(s.p - corner, axis=1) < 2e-3
    assert float(np.max(dist[near])) > 0.5 * tol_mm * 1e-3  # the corner is cut
    # and it is not stopped at: the speed stays up through the corner
    assert float(np.min(np.linalg.norm(s.v[near], axis=1))) > 0.01
    assert float(np.min(np.linalg.norm(s.p - corner, axis=1))) > 1e-5
    assert_within_limits(s)


def line_change_time(path, line: int) -> float:
    """The time the executed line becomes ``line`` (bisection on line_at)."""
    lo, hi = 0.0, path.duration_s
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        if path.line_at(mid) >= line:
            hi = mid
        else:
            lo = mid
    return hi


@pytest.mark.parametrize(('text', 'blended'), [
    # a line into a G3 arc (a right turn), the arc on into a tangent line
    ('G64 P0.05\nG1 X20 F3000\nG3 X30 Y10 I10 J0\nG1 X10 Y10\nM2\n', [True, False]),
    # a line into a G2 arc, the G2 arc into another (left turns)
    ('G64 P0.05\nG1 X10 F3000\nG2 X20 Y0 I5 J0\nG2 X25 Y-5 I0 J-5\nM2\n', [True, True]),
    # G18: a line into an arc in the XZ plane and the arc into a line
    ('G18 G64 P0.05\nG1 X10 F3000\nG2 X20 Z0 I5 K0\nG1 X30\nM2\n', [True, True]),
], ids=['line-arc', 'arc-arc', 'g18'])
def test_g64_corners_with_arcs_are_blended_within_the_tolerance(text, blended):
    prog, path = plan(text)
    s = sample_all(path)
    moves = motion_moves(prog)
    assert_within_limits(s)
    assert_continuous(s, MACHINE)
    assert float(np.max(path_deviation(prog, s))) <= 1e-9
    tol = moves[0].path.tolerance_m
    for (first, second), cut in zip(itertools.pairwise(moves), blended, strict=True):
        corner = np.array(first.end_m)
        near = np.linalg.norm(s.p - corner, axis=1) < 1e-3
        dist = np.minimum(move_distance(s.p[near], first), move_distance(s.p[near], second))
        speed = np.linalg.norm(s.v[near], axis=1)
        if cut:  # cut within the tolerance, not stopped at (a kept corner: ~1 mm/s)
            assert float(np.max(dist)) > 0.5 * tol
            assert float(np.min(np.linalg.norm(s.p - corner, axis=1))) > 1e-5
            assert float(np.min(speed)) > 0.005
        else:  # tangent: on the programmed path through the joint, at speed
            assert float(np.max(dist)) <= 1e-9
            assert float(np.min(speed)) > 0.005


def test_corners_of_a_helix_keep_their_point():
    # a line into a helix and the helix into a line: not in one plane, not blended
    prog, path = plan('G64 P0.05\nG1 X10 F3000\nG3 X20 Y0 Z2 I5 J0\nG1 X30\nM2\n')
    s = sample_all(path)
    for move in motion_moves(prog)[:2]:
        corner = np.array(move.end_m)
        d = np.linalg.norm(s.p - corner, axis=1)
        k = int(np.argmin(d))
        assert d[k] <= np.linalg.norm(s.v[k]) * DT + 1e-12
    assert float(np.max(path_deviation(prog, s))) <= 1e-9
    assert_within_limits(s)
    assert_continuous(s, MACHINE)


def test_look_ahead_spans_more_than_fifty_blocks():
    # 400 collinear 0.5 mm blocks at F6000: each block changes the speed a little (it
    # starts and ends at rest in acceleration), so reaching F and stopping at the end
    # takes about a hundred blocks each way; a 50-block look-ahead could not reach F
    blocks = ['G0 X-100', 'G1 X-99.5 F6000'] + [f'G1 X{-100 + 0.5 * k:.1f}'
                                                 for k in range(2, 401)]
    _, path = plan('\n'.join(blocks) + '\nM2\n')
    s = sample_all(path)
    chain = s.line >= 2
    speed = np.linalg.norm(s.v[chain], axis=1)
    assert float(np.max(speed)) == pytest.approx(0.1, abs=1e-12)
    top = np.flatnonzero(speed >= 0.1 - 1e-12)
    lines = s.line[chain]
    assert lines[-1] - lines[top[-1]] > 50  # the stop begins more than 50 blocks early
    assert lines[top[0]] - 2 > 50
    assert_within_limits(s)
    assert_continuous(s, MACHINE, acceleration=True)


def test_g61_1_stops_at_every_block_end():
    prog, path = plan('G61.1\nG1 X10 F6000\nG1 X20\nG1 X20 Y10\nG0 X0 Y0\nM2\n')
    moves = motion_moves(prog)
    for first, second in itertools.pairwise(moves):
        hi = line_change_time(path, second.source.line)
        for t in (hi - 1e-9, hi):
            smp = path.sample(t)
            assert np.linalg.norm(smp.velocity) < 1e-6
            assert np.linalg.norm(smp.position - np.array(first.end_m)) < 1e-9
    s = sample_all(path)
    assert_within_limits(s)
    assert float(np.max(path_deviation(prog, s))) <= 1e-9


def test_g61_keeps_the_corner_point():
    prog, path = plan('G61\nG1 X20 F6000\nG1 X20 Y20\nM2\n')
    s = sample_all(path)
    corner = np.array(motion_moves(prog)[0].end_m)
    d = np.linalg.norm(s.p - corner, axis=1)
    k = int(np.argmin(d))
    assert d[k] <= np.linalg.norm(s.v[k]) * DT + 1e-12
    assert float(np.max(path_deviation(prog, s))) <= 1e-9
    assert_within_limits(s)


def test_dwell_rests_for_its_time():
    prog, path = plan('G1 X10 F6000\nG4 P0.5\nG1 X20\nM2\n')
    _, without = plan('G61.1\nG1 X10 F6000\nG1 X20\nM2\n')
    assert path.duration_s == pytest.approx(without.duration_s + 0.5, abs=1e-9)
    s = sample_all(path)
    at_rest = np.all(s.v == 0.0, axis=1)
    inner = at_rest & (s.t > 0.0) & (s.t < path.duration_s)
    assert abs(int(np.sum(inner)) * DT - 0.5) <= 1.5 * DT
    point = np.array(motion_moves(prog)[0].end_m)
    assert np.all(np.linalg.norm(s.p[inner] - point, axis=1) < 1e-12)
    mid = float(np.mean(s.t[inner]))
    assert path.dwelling(mid) and path.resting(mid)
    assert not path.dwelling(0.5 * float(s.t[inner][0]))


# -- the workspace -----------------------------------------------------------------------

def test_program_leaving_the_workspace_names_its_first_block():
    text = 'G1 X50 F6000\nG1 X100 Y50\nG1 X350\nG1 X400\nM2\n'
    with pytest.raises(PlanError, match=rf'^{FILE}:3: .*leaves the workspace'):
        plan(text)


def test_arc_bulging_out_of_the_workspace_is_found_between_its_ends():
    # both ends ~255 mm from the axis (inside); the arc passes X300 (outside)
    text = 'G0 X250 Y-50\nG1 X251 F3000\nG3 X251 Y50 I-1 J50\nG1 X0 Y0\nM2\n'
    for pt in ((0.251, -0.05, -0.5), (0.251, 0.05, -0.5)):
        KIN.tip_to_pose(pt)
    with pytest.raises(PlanError, match=rf'^{FILE}:3: .*leaves the workspace'):
        plan(text)


# -- random programs ---------------------------------------------------------------------

REACH_MM = 100.0
Z_MM = 20.0


@st.composite
def programs(draw, max_blocks: int = 6) -> str:
    """Random G0/G1/G2/G3 mixes near X0 Y0 Z0, with exact decimal arcs (quarter turns
    about centres on an axis through the start), random feeds, path modes, G64 P."""
    x = y = z = 0  # 0.01 mm units
    lines = ['G21 G90 G17']
    n = draw(st.integers(2, max_blocks))
    plane = 'G17'
    for _ in range(n):
        mode = draw(st.sampled_from(['', '', 'G64', 'G64 P0.01', 'G64 P0.2', 'G64 P1',
                                     'G61', 'G61.1']))
        feed = draw(st.integers(1200, 16000))
        kind = draw(st.sampled_from(['G0', 'G1', 'G1', 'G1', 'G2', 'G3']))
        if mode:
            lines.append(mode)
        words = []
        if kind in ('G0', 'G1'):
            for _ in range(20):
                dx, dy = draw(st.integers(-2000, 2000)), draw(st.integers(-2000, 2000))
                dz = draw(st.sampled_from([0, 0, 0, draw(st.integers(-500, 500))]))
                nx, ny, nz = x + dx, y + dy, z + dz
                if math.hypot(nx, ny) <= REACH_MM * 100 and abs(nz) <= Z_MM * 100:
                    break
            else:
                nx, ny, nz = x, y, z
            words.append(f'{kind} X{nx / 100:.2f} Y{ny / 100:.2f} Z{nz / 100:.2f}')
            if kind == 'G1':
                words.append(f'F{feed}')
            x, y, z = nx, ny, nz
        else:
            new_plane = draw(st.sampled_from(['G17', 'G17', 'G17', 'G18', 'G19']))
            axes = {'G17': (0, 1, 2), 'G18': (2, 0, 1), 'G19': (1, 2, 0)}[new_plane]
            r = draw(st.integers(50, 1500))
            if new_plane != 'G17':
                r = min(r, 900)
            quarters = draw(st.integers(1, 4))
            a0 = draw(st.integers(0, 3))
            pos = [x, y, z]
            # centre = pos - r (cos a0, sin a0) in the plane's (first, second) axes
            ca, sa = [(1, 0), (0, 1), (-1, 0), (0, -1)][a0]
            centre = list(pos)
            centre[axes[0]] -= r * ca
            centre[axes[1]] -= r * sa
            sense = 1 if kind == 'G3' else -1
            a1 = (a0 + sense * quarters) % 4
            cb, sb = [(1, 0), (0, 1), (-1, 0), (0, -1)][a1]
            end = list(centre)
            end[axes[0]] += r * cb
            end[axes[1]] += r * sb
            rise = draw(st.sampled_from([0, 0, draw(st.integers(-300, 300))]))
            end[axes[2]] += rise
            lo = [centre[i] - r for i in range(3)]
            hi = [centre[i] + r for i in range(3)]
            lo[axes[2]] = min(pos[axes[2]], end[axes[2]])
            hi[axes[2]] = max(pos[axes[2]], end[axes[2]])
            if (max(math.hypot(px, py) for px in (lo[0], hi[0]) for py in (lo[1], hi[1]))
                    > REACH_MM * 100 or max(abs(lo[2]), abs(hi[2])) > Z_MM * 100):
                continue
            if new_plane != plane:
                words.append(new_plane)
                plane = new_plane
            offs = [centre[i] - pos[i] for i in range(3)]
            letters = {'G17': 'IJ', 'G18': 'KI', 'G19': 'JK'}[new_plane]
            names = 'XYZ'
            words.append(kind + ''.join(f' {names[i]}{end[i] / 100:.2f}' for i in range(3)))
            for letter, i in zip(letters, axes[:2], strict=True):
                words.append(f'{letter}{offs[i] / 100:.2f}')
            words.append(f'F{feed}')
            x, y, z = end
        lines.append(' '.join(words))
    lines.append('M2')
    return '\n'.join(lines) + '\n'


SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@SETTINGS
@given(programs(), st.sampled_from([MACHINE, TIGHT_RODS]))
def test_random_programs_stay_within_every_limit_and_the_tolerance(text, machine):
    prog, path = plan(text, machine)
    s = sample_all(path)
    assert_within_limits(s, machine)
    dev = path_deviation(prog, s)
    assert float(np.max(dev)) <= 1e-9, (float(np.max(dev)), s.t[int(np.argmax(dev))])
    assert_continuous(s, machine)
    assert np.linalg.norm(s.p[-1] - end_point(prog)) < 1e-12
    assert np.all(s.v[-1] == 0.0)


# -- re-timing: feed override, hold, resume ----------------------------------------------

def run_with_events(path, events, dt: float = DT, limit_s: float = 600.0) -> Samples:
    """Sample at the control rate as the trajectory generator does, applying each event
    (time, kind, scale) at its time; the state at an event's time must not change."""
    events = sorted(events, key=lambda e: e[0])
    times = []
    k = 0
    i = 0
    while True:
        t = k * dt
        while i < len(events) and events[i][0] <= t:
            te, kind, scale = events[i]
            before = path.sample(te)
            if kind == 'scale':
                path.set_feed_scale(te, scale)
            elif kind == 'hold':
                path.hold(te)
            else:
                path.resume(te)
            after = path.sample(te)
            for name in ('position', 'velocity', 'acceleration'):
                assert np.allclose(getattr(before, name), getattr(after, name),
                                   rtol=0, atol=1e-12), (kind, te, name)
            i += 1
        times.append(t)
        if i >= len(events) and t > path.duration_s + 2 * dt:
            break
        assert t < limit_s, 'the motion does not end'
        k += 1
    return _collect(path, times)


@st.composite
def events(draw, duration: float):
    out = []
    for _ in range(draw(st.integers(1, 4))):
        t = draw(st.floats(0.0, max(duration, 1e-3), allow_nan=False))
        if draw(st.booleans()):
            out.append((t, 'scale', draw(st.floats(0.1, 2.0))))
        else:
            out.append((t, 'hold', 0.0))
            out.append((t + draw(st.sampled_from([0.0, 0.01, 0.2, 1.5])), 'resume', 0.0))
    return out


@SETTINGS
@given(programs(max_blocks=4), st.sampled_from([MACHINE, TIGHT_RODS]), st.data())
def test_override_and_hold_at_random_times_keep_the_limits_and_continuity(text, machine,
                                                                          data):
    prog, path = plan(text, machine)
    evs = data.draw(events(path.duration_s))
    s = run_with_events(path, evs)
    assert_within_limits(s, machine)
    assert_continuous(s, machine)
    dev = path_deviation(prog, s)
    assert float(np.max(dev)) <= 1e-9, (float(np.max(dev)), s.t[int(np.argmax(dev))])
    assert math.isfinite(path.duration_s)
    assert np.linalg.norm(s.p[-1] - end_point(prog)) < 1e-12
    assert np.all(s.v[-1] == 0.0)
    # a hold long enough to stop in rests on the path before its resume
    for (t_h, kind, _), (t_r, _, _) in itertools.pairwise(sorted(evs)):
        if kind == 'hold' and t_r - t_h >= 1.5:
            rest = (s.t > t_h) & (s.t <= t_r)
            assert np.any(np.all(s.v[rest] == 0.0, axis=1))


STRAIGHT = 'G1 X10 F6000\nG1 X30 F15000\nG1 X35 F1500\nG1 X80 F12000\nG0 X-40\nM2\n'


@settings(max_examples=20, deadline=None, derandomize=True)
@given(st.data())
def test_override_and_hold_on_a_straight_path_keep_the_acceleration_continuous(data):
    _, path = plan(STRAIGHT)
    evs = data.draw(events(path.duration_s))
    s = run_with_events(path, evs)
    assert_within_limits(s)
    assert_continuous(s, MACHINE, acceleration=True)
    assert np.all(np.abs(s.p[:, 1:] - np.array(WORK_OFFSET)[1:]) < 1e-12)


def test_hold_stops_and_resume_completes_the_program():
    prog, path = plan(MIXED)
    t_hold = 0.4 * path.duration_s
    s = run_with_events(path, [(t_hold, 'hold', 0.0), (t_hold + 3.0, 'resume', 0.0)])
    rest = (s.t > t_hold + 1.0) & (s.t < t_hold + 3.0)
    assert np.all(s.v[rest] == 0.0) and np.all(s.a[rest] == 0.0)
    assert np.ptp(s.p[rest], axis=0).max() == 0.0
    assert float(np.max(path_deviation(prog, s))) <= 1e-9
    end = np.array(motion_moves(prog)[-1].end_m)
    assert np.linalg.norm(s.p[-1] - end) < 1e-12
    assert_within_limits(s)
    assert_continuous(s, MACHINE)


def test_feed_override_scales_the_cruise():
    _, path = plan('G1 X60 F6000\nM2\n', FREE_RODS)
    path.set_feed_scale(0.2, 0.5)
    s = sample_all(path)
    speed = np.linalg.norm(s.v, axis=1)
    assert float(np.max(speed[s.t > 0.5])) == pytest.approx(0.05, abs=1e-12)
    with pytest.raises(ValueError, match='feed scale'):
        path.set_feed_scale(0.3, 2.5)
