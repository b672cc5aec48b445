"""nc.report: the distance to the programmed path, the plan report, `engraver plan`."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from engraver_ros.cli import main
from engraver_ros.core import Kinematics, MachineParams
from engraver_ros.core.params import load_machine_params
from engraver_ros.nc.distance import path_distance, programmed_path
from engraver_ros.nc.geometry import Arc, Line, Primitive
from engraver_ros.nc.moves import ArcFeed, StraightFeed, Traverse
from engraver_ros.nc.report import format_report, plan_report, plot_plan, sample_plan
from engraver_ros.nc.rods import rod_motion_of_tips
from engraver_ros.nc.run import ProgramRun, load_program_run

REPO = Path(__file__).resolve().parents[2]
PROGRAMS = REPO / 'config' / 'programs'
SHIPPED = ('paper_circle', 'rounded_rectangle', 'engraving_text')
RATE_HZ = 1000.0
#: Round-off room on "at most the limit" and "at most the tolerance".
EPS = 1e-9


# -- brute force --------------------------------------------------------------------------

def _brute(points: np.ndarray, prims: list[Primitive], step: float = 2e-5) -> np.ndarray:
    """Distance by dense sampling of every primitive, then a golden-section refinement
    around the best sample of each primitive that may hold the nearest point: a distance
    to a point of the path, within ~1e-12 of the least one."""
    n_pts = len(points)
    sampled = np.full((len(prims), n_pts), np.inf)
    at = np.zeros((len(prims), n_pts))
    halfs = np.zeros(len(prims))
    for k, prim in enumerate(prims):
        n = max(int(prim.length / step), 50)
        if isinstance(prim, Arc):
            n = max(n, int(prim.angle / 1e-3))
        s = np.linspace(0.0, prim.length, n + 1)
        q = prim.eval_many(s)[0]
        d = np.linalg.norm(points[:, None, :] - q[None, :, :], axis=2)
        j = np.argmin(d, axis=1)
        sampled[k], at[k] = d[np.arange(n_pts), j], s[j]
        halfs[k] = prim.length / n
    best = sampled.min(axis=0)
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    for k, prim in enumerate(prims):
        h = halfs[k]
        todo = np.flatnonzero(sampled[k] <= best + 2.0 * h * prim.speed_max)
        if not todo.size:
            continue
        x = points[todo]
        a = np.maximum(at[k, todo] - h, 0.0)
        b = np.minimum(at[k, todo] + h, prim.length)
        for _ in range(80):
            c, e = b - golden * (b - a), a + golden * (b - a)
            fc = np.linalg.norm(prim.eval_many(c)[0] - x, axis=1)
            fe = np.linalg.norm(prim.eval_many(e)[0] - x, axis=1)
            b, a = np.where(fc < fe, e, b), np.where(fc < fe, a, c)
        ref = np.linalg.norm(prim.eval_many(0.5 * (a + b))[0] - x, axis=1)
        best[todo] = np.minimum(best[todo], ref)
    return best


def _points_around(prim: Primitive, rng: np.random.Generator, near: int = 30, far: int = 20,
                   scale: float = 0.05) -> np.ndarray:
    on = prim.eval_many(rng.uniform(0.0, prim.length, near))[0]
    centre = prim.eval(0.5 * prim.length)[0]
    return np.vstack((on + rng.normal(size=on.shape) * 2e-4,
                      centre + rng.normal(size=(far, 3)) * scale,
                      # beyond the ends, along the tangents
                      prim.eval(0.0)[0] - 0.01 * np.asarray(prim.tangent(0.0)),
                      prim.eval(prim.length)[0] + 0.01 * np.asarray(prim.tangent(prim.length))))


def _check(points: np.ndarray, prims: list[Primitive]) -> None:
    exact = path_distance(points, prims)
    ref = _brute(points, prims)
    assert np.all(exact <= ref + 1e-12)  # never more than a distance to a path point
    np.testing.assert_allclose(exact, ref, atol=1e-9, rtol=0)


def _arc(start: Any, end: Any, center: Any, normal: Any, angle: float) -> Arc:
    return Arc.make(np.array(start, float), np.array(end, float), np.array(center, float),
                    np.array(normal, float), angle, 0)


# -- path_distance ------------------------------------------------------------------------

def test_lines_against_brute_force() -> None:
    rng = np.random.default_rng(1)
    for _ in range(3):
        a, b = rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.05
        line = Line.between(a, b, 0)
        assert line is not None
        _check(_points_around(line, rng), [line])


@pytest.mark.parametrize('plane', ['G17', 'G18', 'G19'])
@pytest.mark.parametrize('turn', [1.0, -1.0])  # G3 (counterclockwise about the axis), G2
def test_plane_arcs_against_brute_force(plane: str, turn: float) -> None:
    rng = np.random.default_rng(2)
    axis = {'G17': 2, 'G18': 1, 'G19': 0}[plane]
    normal = np.zeros(3)
    normal[axis] = turn
    c = np.array([0.01, -0.02, -0.45])
    u = np.zeros(3)
    u[(axis + 1) % 3] = 1.0
    v = np.cross(normal, u)
    r = 0.04
    for angle in (0.7, 2.5, 4.5, 2.0 * math.pi, 3.0 * 2.0 * math.pi + 1.0):
        start = c + r * u
        end = c + r * (math.cos(angle) * u + math.sin(angle) * v)
        arc = _arc(start, end, c, normal, angle)
        assert np.linalg.norm(arc.drift) < 1e-12 and arc.rise == 0.0  # the closed form
        pts = _points_around(arc, rng)
        pts = np.vstack((pts, c, c + 0.03 * normal))  # on the axis: every point is nearest
        _check(pts, [arc])


@pytest.mark.parametrize('normal', [(0, 0, 1), (0, 0, -1), (0, -1, 0), (1, 0, 0)])
def test_helices_against_brute_force(normal: tuple[int, int, int]) -> None:
    rng = np.random.default_rng(3)
    n = np.array(normal, float)
    u = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.5 else np.array([1.0, 0.0, 0.0])
    v = np.cross(n, u)
    c = np.array([0.0, 0.01, -0.5])
    r = 0.03
    for angle, rise in ((1.3, 0.004), (5.0, -0.01), (2.0 * math.pi * 2.5, 0.05),
                        (2.0 * math.pi, 0.002)):
        start = c + r * u
        end = c + r * (math.cos(angle) * u + math.sin(angle) * v) + rise * n
        helix = _arc(start, end, c, n, angle)
        pts = np.vstack((_points_around(helix, rng, scale=0.03),
                         c + n * rng.uniform(-0.02, 0.06, size=(8, 1))))  # on the axis
        _check(pts, [helix])


def test_arc_with_drift_against_brute_force() -> None:
    # an end radius 0.02 mm off the start's (within the interpreter's 0.028 mm): the arc
    # spreads it along its angle (a drift in its plane), not a plane circle any more
    rng = np.random.default_rng(4)
    c, r, angle = np.array([0.0, 0.0, -0.5]), 0.05, 2.0
    end = c + (r + 2e-5) * np.array([math.cos(angle), math.sin(angle), 0.0])
    arc = _arc(c + np.array([r, 0.0, 0.0]), end, c, (0, 0, 1), angle)
    assert np.linalg.norm(arc.drift) > 1e-6
    _check(_points_around(arc, rng), [arc])


def test_far_drifting_curve_against_brute_force() -> None:
    # not an arc the interpreter makes (its ends disagree with the centre by 100 mm): the
    # curve is still measured right
    rng = np.random.default_rng(9)
    arc = _arc((0, 0.05, -0.5), (0.05, 0, -0.49), (0, 0, -0.5), (0, 0, -1), 1.5 * math.pi)
    assert np.linalg.norm(arc.drift) > 0.05
    _check(_points_around(arc, rng), [arc])
    pts = arc.eval_many(rng.uniform(0, arc.length, 50))[0]
    assert float(path_distance(pts, [arc]).max()) < 1e-12


def test_points_on_the_path_are_at_zero() -> None:
    rng = np.random.default_rng(5)
    prims: list[Primitive] = [
        _arc((0.05, 0, -0.5), (0, 0.05, -0.5), (0, 0, -0.5), (0, 0, 1), math.pi / 2),
        _arc((0, 0.05, -0.5), (-0.05, 0, -0.49), (0, 0, -0.5), (0, 0, -1), 1.5 * math.pi),
        _arc((0.0, 0.0, -0.45), (0.0, 0.0, -0.45), (0.0, 0.02, -0.45), (1, 0, 0), 2 * math.pi),
    ]
    line = Line.between(np.array([-0.05, 0, -0.49]), np.array([0.0, -0.02, -0.47]), 3)
    assert line is not None
    prims.append(line)
    for prim in prims:
        pts = prim.eval_many(np.concatenate(([0.0, prim.length],
                                             rng.uniform(0, prim.length, 50))))[0]
        assert float(path_distance(pts, prims).max()) < 1e-12
        assert float(path_distance(pts, [prim]).max()) < 1e-12


def _random_path(rng: np.random.Generator, count: int, step: float = 0.002) -> list[Primitive]:
    prims: list[Primitive] = []
    p = np.array([0.0, 0.0, -0.5])
    for i in range(count):
        if i % 3 == 0:
            d = rng.normal(size=2)
            d = step * d / np.linalg.norm(d)
            centre = p + np.array([d[0], d[1], 0.0])
            angle = float(rng.uniform(0.3, 3.0))
            rot = np.array([[math.cos(angle), -math.sin(angle)],
                            [math.sin(angle), math.cos(angle)]])
            q2 = centre[:2] + rot @ (p[:2] - centre[:2])
            rise = float(rng.choice([0.0, 0.001]))
            q = np.array([q2[0], q2[1], p[2] + rise])
            prims.append(Arc.make(p, q, centre, np.array([0.0, 0.0, 1.0]), angle, i))
        else:
            q = p + rng.normal(size=3) * step
            line = Line.between(p, q, i)
            assert line is not None
            prims.append(line)
        p = q
    return prims


def test_many_primitives_and_far_points_against_brute_force() -> None:
    rng = np.random.default_rng(6)
    prims = _random_path(rng, 60)
    ends = np.array([p.eval(0.0)[0] for p in prims])
    near = ends[rng.integers(0, len(ends), 40)] + rng.normal(size=(40, 3)) * 1e-3
    far = np.array([0.0, 0.0, -0.5]) + rng.normal(size=(10, 3)) * np.array([0.5, 0.5, 5.0])
    _check(np.vstack((near, far)), prims)


def test_a_bag_sized_case_matches_brute_force() -> None:
    """100 k points against 10 k primitives (a long program's bag; its speed is a
    benchmark figure, not a test): a sample of them against brute force."""
    rng = np.random.default_rng(7)
    prims = _random_path(rng, 10_000)
    s = [p.eval_many(np.linspace(0.0, p.length, 10))[0] for p in prims]
    pts = np.vstack(s) + rng.normal(size=(100_000, 3)) * 2e-4
    d = path_distance(pts, prims)
    sub = rng.choice(len(pts), 8, replace=False)
    np.testing.assert_allclose(d[sub], _brute(pts[sub], prims, step=2e-4), atol=1e-9, rtol=0)


def test_path_distance_edges() -> None:
    line = Line.between(np.zeros(3), np.ones(3), 0)
    assert line is not None
    assert np.all(np.isinf(path_distance(np.zeros((2, 3)), [])))
    assert path_distance(np.zeros((0, 3)), [line]).shape == (0,)
    with pytest.raises(ValueError, match='finite'):
        path_distance([[math.nan, 0.0, 0.0]], [line])


# -- rods ---------------------------------------------------------------------------------

def test_rod_motion_of_tips_is_the_scalar_ik(params: MachineParams) -> None:
    rng = np.random.default_rng(8)
    kin = Kinematics(params)
    tips = np.array([0.0, 0.0, -0.5]) + rng.uniform(-0.08, 0.08, size=(40, 3))
    vel = rng.normal(size=(40, 3)) * 0.2
    acc = rng.normal(size=(40, 3)) * 2.0
    lengths, rates, accels = rod_motion_of_tips(params, tips, vel, acc)
    for i in range(len(tips)):
        ln, rt, ac = kin.rod_motion_from_tip(tips[i], vel[i], acc[i])
        np.testing.assert_allclose(lengths[i], ln, atol=1e-14, rtol=0)
        np.testing.assert_allclose(rates[i], rt, atol=1e-13, rtol=0)
        np.testing.assert_allclose(accels[i], ac, atol=1e-12, rtol=0)


# -- plan_report on the shipped programs ----------------------------------------------------

@pytest.fixture(scope='module')
def machine() -> MachineParams:
    return load_machine_params(REPO / 'config' / 'machine.yaml')


@pytest.fixture(scope='module')
def planned(machine: MachineParams) -> dict[str, tuple[ProgramRun, Any, dict[str, Any]]]:
    out = {}
    for name in SHIPPED:
        run = load_program_run({'file': str(PROGRAMS / f'{name}.ngc')}, machine, RATE_HZ)
        samples = sample_plan(run, machine, RATE_HZ)
        out[name] = (run, samples, plan_report(run, machine, RATE_HZ, samples))
    return out


@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_programs_within_the_limits(name: str, planned: dict[str, Any]) -> None:
    _, _, rep = planned[name]
    assert rep['path_velocity']['ratio'] <= 1.0 + EPS
    assert rep['path_acceleration']['ratio'] <= 1.0 + EPS
    for rod in rep['rods'].values():
        assert rod['velocity']['ratio'] <= 1.0 + EPS
        assert rod['acceleration']['ratio'] <= 1.0 + EPS
    assert rep['limit_ratio_max'] <= 1.0 + EPS
    assert rep['deviation']['max_m'] <= rep['g64_tolerance_m'] + EPS
    assert rep['program_sha256'] == planned[name][0].program.sha256
    json.dumps(rep)  # JSON-ready


@pytest.mark.parametrize('name', SHIPPED)
def test_samples_and_rods_match_the_scalar_path(name: str, planned: dict[str, Any],
                                                machine: MachineParams) -> None:
    run, smp, rep = planned[name]
    kin = Kinematics(machine)
    assert smp.time_s[0] == 0.0 and smp.time_s[-1] == pytest.approx(run.path.duration_s)
    assert np.all(np.diff(smp.time_s) <= 1.0 / RATE_HZ + 1e-12)
    h = 1e-6
    for i in np.linspace(0, len(smp.time_s) - 1, 9).astype(int)[1:-1]:
        t = float(smp.time_s[i])
        ref = run.path.sample(t)
        np.testing.assert_allclose(smp.position_m[i], ref.position, atol=1e-15, rtol=0)
        np.testing.assert_allclose(smp.velocity_m_s[i], ref.velocity, atol=1e-15, rtol=0)
        ln, rt, ac = kin.rod_motion_from_tip(ref.position, ref.velocity, ref.acceleration)
        np.testing.assert_allclose(smp.rod_length_m[i], ln, atol=1e-14, rtol=0)
        np.testing.assert_allclose(smp.rod_velocity_m_s[i], rt, atol=1e-13, rtol=0)
        np.testing.assert_allclose(smp.rod_acceleration_m_s2[i], ac, atol=1e-12, rtol=0)
        assert smp.line[i] == run.path.line_at(t)
        # cross-check the rates by finite differences of the IK along the planned path
        qp = kin.rod_lengths(kin.tip_to_pose(run.path.sample(t + h).position))
        qm = kin.rod_lengths(kin.tip_to_pose(run.path.sample(t - h).position))
        np.testing.assert_allclose((qp - qm) / (2 * h), rt, atol=1e-6, rtol=0)
    # the reported peaks are the samples' largest
    for j, rod in enumerate(rep['rods'].values()):
        assert rod['velocity']['peak_m_s'] == float(np.abs(smp.rod_velocity_m_s[:, j]).max())
        assert rod['acceleration']['peak_m_s2'] == float(
            np.abs(smp.rod_acceleration_m_s2[:, j]).max())


def test_paper_circle_report(planned: dict[str, Any]) -> None:
    run, _, rep = planned['paper_circle']
    assert rep['deviation']['max_m'] <= rep['g64_tolerance_m']
    assert rep['g64_tolerance_m'] == pytest.approx(2e-5)
    assert rep['path_modes'] == ['G64']
    assert rep['moves']['traverse'] == 1 and rep['moves']['arc_feed'] == 1
    seg = rep['segments']
    assert seg['total'] == seg['lines'] + seg['arcs'] + seg['blends'] == len(run.path.segments)
    assert seg['lines'] >= 1 and seg['arcs'] >= 1  # the traverse and the circle
    assert rep['feed_length_m'] == pytest.approx(2 * math.pi * 0.1, rel=1e-9)
    assert rep['work_offset_m'] == [0.0, 0.0, -0.5]
    assert rep['duration_s'] == run.path.duration_s
    text = format_report(rep)
    assert 'rod3 acceleration [m/s^2]' in text and 'G64 P0.02 mm' in text


def test_programmed_path_is_the_moves(planned: dict[str, Any]) -> None:
    run, _, rep = planned['rounded_rectangle']
    prims = programmed_path(run.program)
    motion = [m for m in run.program.moves if isinstance(m, (Traverse, StraightFeed, ArcFeed))]
    assert len(prims) == len(motion)
    for prim in prims:
        move = run.program.moves[prim.move]
        assert isinstance(prim, Arc) == isinstance(move, ArcFeed)
        np.testing.assert_allclose(prim.eval(0.0)[0], move.start_m, atol=1e-12)  # type: ignore[union-attr]
        np.testing.assert_allclose(prim.eval(prim.length)[0], move.end_m, atol=1e-12)  # type: ignore[union-attr]
    assert rep['segments']['blends'] > 0  # the line-line corners are blended under G64


def test_plot_plan(planned: dict[str, Any], machine: MachineParams, tmp_path: Path) -> None:
    run, smp, _ = planned['rounded_rectangle']
    out = plot_plan(run, smp, tmp_path / 'sub' / 'plan.png', machine)
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


# -- engraver plan --------------------------------------------------------------------------

def test_cli_plan_paper_circle(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                               capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    rc = main(['plan', str(PROGRAMS / 'paper_circle.ngc'), '--json', 'plan.json'])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert 'path velocity [mm/s]' in out.out and 'deviation from the programmed path' in out.out
    assert (tmp_path / 'paper_circle_plan.png').is_file()  # the default figure, here
    rep = json.loads((tmp_path / 'plan.json').read_text())
    for key in ('program_file', 'program_sha256', 'work_offset_m', 'blocks', 'moves',
                'segments', 'duration_s', 'path_length_m', 'path_velocity',
                'path_acceleration', 'rods', 'rod_velocity_ratio', 'rod_acceleration_ratio',
                'deviation', 'g64_tolerance_m', 'machine_file', 'rate_hz'):
        assert key in rep, key
    assert set(rep['rods']) == {'rod1', 'rod2', 'rod3'}
    assert rep['deviation']['max_m'] <= rep['g64_tolerance_m']


def test_cli_plan_options(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                          capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    rc = main(['plan', str(PROGRAMS / 'paper_circle.ngc'), '--png', '', '--json', 'p.json',
               '--work-offset-mm', '0', '0', '-480', '--rate-hz', '500',
               '--machine', str(REPO / 'config' / 'machine.yaml')])
    assert rc == 0, capsys.readouterr().err
    assert not list(tmp_path.glob('*.png'))
    rep = json.loads((tmp_path / 'p.json').read_text())
    assert rep['work_offset_m'] == pytest.approx([0.0, 0.0, -0.48])
    assert rep['rate_hz'] == 500.0


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith('engraver: error: ')
    return err


def test_cli_plan_bad_program(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                              capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    bad = tmp_path / 'bad.ngc'
    bad.write_text('%\nG21 G90\nG5 X1\nM2\n%\n')
    assert main(['plan', str(bad)]) == 2
    assert 'bad.ngc:3' in _error(capsys)
    assert not list(tmp_path.glob('*.png'))


def test_cli_plan_missing_program(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(['plan', str(tmp_path / 'nowhere.ngc')]) == 2
    assert 'nowhere.ngc' in _error(capsys)


def test_cli_plan_outside_the_workspace(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    far = tmp_path / 'far.ngc'
    far.write_text('%\nG21 G90 G94\nG1 X400 F100\nM2\n%\n')
    assert main(['plan', str(far)]) == 2
    err = _error(capsys)
    assert 'far.ngc:3' in err and 'workspace' in err
