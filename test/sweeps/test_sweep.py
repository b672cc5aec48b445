"""Sweeps: the spec's errors with their line, the points and seeds, a real Dask cluster
(local, and a scheduler with two workers started here) against the points run one by one,
a resumed sweep, a point that fails."""

from __future__ import annotations

import json
import math
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from distributed import Client
from rosutil import alive, descendants

from engraver_ros.sweeps.engine import run_sweep
from engraver_ros.sweeps.points import check_points, expand
from engraver_ros.sweeps.run import PointTask, run_point
from engraver_ros.sweeps.spec import SweepError, load_spec

REPO = Path(__file__).resolve().parents[2]
#: Eight short points: two laws' gains (zip) x two push levels x two push starts.
EIGHT = """name: eight
base:
  scenario: experiment_1kN.yaml
  law: computed_torque
seed: 20261223
grid:
  scenario.duration_s: [0.4]
  scenario.disturbance.magnitude_n: [0.0, 1500.0]
  scenario.disturbance.start_s: {linspace: [0.1, 0.2, 2]}
zip:
  controller.computed_torque.kp: [[1000.0, 1000.0, 1000.0], [4000.0, 4000.0, 4000.0]]
  controller.computed_torque.kd: [[63.2, 63.2, 63.2], [126.5, 126.5, 126.5]]
metrics: [settled_tip_error_max_m, rod_force_peak_n, peak_deviation_m, recovery_time_s]
settle_s: 0.2
"""
#: Columns that differ between two runs of one point (the time it took, where it ran).
TIMED = ('wall_s', 'worker')


def write(folder: Path, text: str, name: str = 'spec.yaml') -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


def rows(folder: Path) -> dict[int, dict[str, Any]]:
    """The result table by point, without the timed columns."""
    table = pq.read_table(folder / 'results.parquet').to_pylist()
    out = {int(r['point']): {k: v for k, v in r.items() if k not in TIMED} for r in table}
    assert len(out) == len(table), 'a point has two rows'
    return out


def same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Rows equal, NaN equal to NaN (metrics bit for bit)."""
    return a.keys() == b.keys() and all(
        (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
        or x == y for x, y in ((a[k], b[k]) for k in a))


@pytest.fixture(scope='module')
def eight(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The eight-point sweep on a local cluster of two workers, and each point run here."""
    folder = tmp_path_factory.mktemp('eight')
    spec_path = write(folder, EIGHT)
    result = run_sweep(spec_path, out=folder / 'sweep', workers=2, progress=None)
    spec = load_spec(spec_path)
    points = expand(spec, 20261223)
    alone = {p.index: run_point(PointTask.of(spec, p, r))
             for p, r in check_points(spec, points, folder / 'points')}
    return {'folder': folder, 'spec': spec_path, 'result': result, 'alone': alone}


@pytest.mark.slow
def test_a_sweep_on_a_local_cluster_equals_its_points_run_one_by_one(
        eight: dict[str, Any]) -> None:
    result, alone = eight['result'], eight['alone']
    assert (result.points, result.ran, result.errors, result.workers) == (8, 8, 0, 2)
    table = rows(result.folder)
    assert sorted(table) == list(range(8))
    for index, row in alone.items():
        expected = {k: v for k, v in row.items() if k not in TIMED}
        assert same(table[index], expected), index
    pushed = [r for r in table.values() if r['param.scenario.disturbance.magnitude_n'] > 0]
    assert len(pushed) == 4 and all(r['metric.peak_deviation_m'] > 0 for r in pushed)
    calm = [r for r in table.values() if r['param.scenario.disturbance.magnitude_n'] == 0]
    assert all(math.isnan(r['metric.peak_deviation_m']) and 'peak_deviation_m' in r['missing']
               for r in calm), 'no push: no deviation figure, and the row says so'
    csv_lines = (result.folder / 'results.csv').read_text().splitlines()
    assert len(csv_lines) == 9 and csv_lines[0].startswith('point,')
    record = json.loads((result.folder / 'sweep.json').read_text())
    assert record['entropy'] == 20261223 and record['spec_sha256'] == load_spec(
        eight['spec']).digest


@pytest.mark.slow
def test_a_rerun_goes_on_from_the_rows_a_killed_sweep_kept(
        eight: dict[str, Any], tmp_path: Path) -> None:
    """Killed between its two writes after three rows: the Parquet table has three, the
    CSV a fourth; the rerun runs the five missing points once each and gives the table of
    the sweep that was never stopped."""
    folder = tmp_path / 'sweep'
    shutil.copytree(eight['result'].folder, folder)
    table = pq.read_table(folder / 'results.parquet')
    pq.write_table(table.slice(0, 3), folder / 'results.parquet')
    kept = {int(r['point']): r['wall_s'] for r in table.slice(0, 3).to_pylist()}
    lines = (folder / 'results.csv').read_text().splitlines()
    (folder / 'results.csv').write_text('\n'.join(lines[:5]) + '\n')
    result = run_sweep(eight['spec'], out=folder, workers=1, progress=None)
    assert (result.ran, result.points) == (5, 8)
    again = pq.read_table(folder / 'results.parquet').to_pylist()
    assert {int(r['point']): r['wall_s'] for r in again[:3]} == kept, 'the rows kept as they were'
    clean = rows(eight['result'].folder)
    assert all(same(r, clean[i]) for i, r in rows(folder).items()) and len(again) == 8
    assert len((folder / 'results.csv').read_text().splitlines()) == 9


@pytest.mark.slow
def test_a_sweep_on_a_dask_scheduler_and_two_workers_started_here(
        eight: dict[str, Any], tmp_path: Path) -> None:
    dask = Path(sys.executable).with_name('dask')
    info = tmp_path / 'scheduler.json'
    procs = [subprocess.Popen([str(dask), 'scheduler', '--host', '127.0.0.1', '--port', '0',
                               '--no-dashboard', '--scheduler-file', str(info)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(info.read_text())['address']
        assert address.startswith('tcp://127.0.0.1:')
        # no nanny: the worker process itself, not one more process that starts it
        procs += [subprocess.Popen([str(dask), 'worker', '--scheduler-file', str(info),
                                    '--nthreads', '1', '--no-dashboard', '--no-nanny',
                                    '--host', '127.0.0.1'],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                  for _ in range(2)]
        # two of the eight points (the first push level), as the remote workers run them
        two = write(tmp_path, EIGHT.replace('magnitude_n: [0.0, 1500.0]', 'magnitude_n: [0.0]')
                    .replace('{linspace: [0.1, 0.2, 2]}', '[0.1]'))
        out = subprocess.run([sys.executable, '-m', 'engraver_ros.cli', 'sweep', str(two),
                              '--scheduler', address, '--out', str(tmp_path / 'remote'),
                              '--quiet'], capture_output=True, text=True, timeout=300, cwd=REPO)
        assert out.returncode == 0, out.stderr
        assert '2 points, 2 run now on ' in out.stdout  # one worker may take both
        with Client(address) as client:
            started = set(client.scheduler_info()['workers'])
    finally:  # the workers, then the scheduler (a worker stopped with it may hang)
        for p in procs[::-1]:
            p.terminate()
            p.wait(timeout=30)
    def values(row: dict[str, Any]) -> str:
        return json.dumps({k: v for k, v in row.items() if k.startswith('param.')})

    clean = {values(r): r for r in rows(eight['result'].folder).values()}
    remote = rows(tmp_path / 'remote')
    assert len(remote) == 2
    ran_on = {r['worker'] for r in pq.read_table(tmp_path / 'remote' / 'results.parquet')
              .to_pylist()}
    assert ran_on and ran_on <= started, (ran_on, started)  # the workers started here
    for row in remote.values():
        local = clean[values(row)]
        assert same({k: v for k, v in row.items() if k not in ('point', 'spec_sha256')},
                    {k: v for k, v in local.items() if k not in ('point', 'spec_sha256')})


def test_a_point_that_fails_is_a_row_with_its_reason(tmp_path: Path) -> None:
    spec = write(tmp_path, """base:
  scenario: experiment_1kN.yaml
grid:
  scenario.duration_s: [0.5]
  scenario.trajectory.feed_m_s: [2.0]
  scenario.trajectory.accel_m_s2: [20.0]
  scenario.trajectory.end_m: [[0.1, 0.0, -0.5], [0.9, 0.0, -0.5]]
metrics: [tip_error_max_m]
""")
    result = run_sweep(spec, out=tmp_path / 'out', workers=1, progress=None)
    table = rows(tmp_path / 'out')
    assert (result.points, result.errors) == (2, 1)
    assert table[0]['status'] == 'ok' and table[0]['error'] == ''
    assert table[1]['status'] == 'error' and math.isnan(table[1]['metric.tip_error_max_m'])
    assert table[1]['error'].startswith('WorkspaceError: pose outside the workspace')


#: A short program in the stock's top plane (mm, work origin on the head axis).
PROGRAM = """%
G17 G21 G90 G94 G64 P0.01
G0 X10 Y0
G1 X20 Y0 F3000
G3 X20 Y10 I0 J5
M2
%
"""


def program_spec(folder: Path, grid: str, program: str = PROGRAM) -> Path:
    """A sweep of ``program`` (as bringup --program runs it, without the workpiece)."""
    write(folder, program, 'p.ngc')
    return write(folder, f"""base:
  program: {folder / 'p.ngc'}
  params_files: [no_workpiece.yaml]
grid:
{grid}metrics: [end_s, contour_max_m, settled_contour_rms_m, depth_rms_m]
""")


def test_a_program_sweep_runs_each_feed_override_as_the_generator_would(
        tmp_path: Path) -> None:
    """A part program's points: the feed override moves the run's end, each row has the
    program's contour figures, and no engraving without a workpiece (missing, named)."""
    spec = load_spec(program_spec(tmp_path, '  feed_override: [0.5, 1.0]\n'))
    checked = check_points(spec, expand(spec, 1), tmp_path / 'points')
    slow, fast = (run_point(PointTask.of(spec, p, r)) for p, r in checked)
    assert slow['status'] == fast['status'] == 'ok', (slow['error'], fast['error'])
    assert slow['metric.end_s'] > fast['metric.end_s'] > 0.0
    assert 0.0 < fast['metric.contour_max_m'] < 0.01
    assert slow['missing'] == fast['missing'] == 'depth_rms_m'


def test_a_program_sweep_is_refused_before_any_run(tmp_path: Path) -> None:
    """A program the interpreter refuses, a whole-number feed override, and a feed override
    without a program: each named with its spec line before any point runs."""
    spec = load_spec(program_spec(tmp_path / 'bad', '  feed_override: [1.0]\n',
                                  PROGRAM.replace('G3 X20', 'G5 X20')))
    with pytest.raises(SweepError, match=r'spec.yaml:1: base: .*p.ngc:5:1: G5'):
        check_points(spec, expand(spec, 1), tmp_path / 'points')
    spec = load_spec(program_spec(tmp_path / 'whole', '  feed_override: [1, 2]\n'))
    with pytest.raises(SweepError, match=r'spec.yaml:5: feed_override: .*decimals'):
        check_points(spec, expand(spec, 1), tmp_path / 'points')
    plain = write(tmp_path, 'base: {scenario: paper_simulation.yaml}\n'
                            'grid:\n  feed_override: [0.5]\nmetrics: [end_s]\n', 'plain.yaml')
    spec = load_spec(plain)
    with pytest.raises(SweepError, match=r'plain.yaml:3: point 0 .*needs a program'):
        check_points(spec, expand(spec, 1), tmp_path / 'points')


#: The shipped sweep specs (a spec names its metrics; a parameter file there does not).
SHIPPED = sorted(p for p in (REPO / 'config' / 'sweeps').glob('*.yaml')
                 if 'metrics:' in p.read_text())


@pytest.mark.parametrize('path', SHIPPED, ids=lambda p: p.name)
def test_every_shipped_sweep_is_a_spec_whose_points_all_check(path: Path,
                                                              tmp_path: Path) -> None:
    """config/sweeps' specs (not ramp_in.yaml, a parameter file they use): every value
    they give a parameter passes the strict parameter files' rules (the points that
    between them hold each value once: the rules check each key alone)."""
    spec = load_spec(path)
    points, seen = expand(spec, spec.seed or 1), set()
    cover = []
    for point in points:
        values = {(k, repr(v)) for k, v in point.values.items()}
        if values - seen:
            cover.append(point)
            seen |= values
    assert len(points) >= 75 and len(check_points(spec, cover, tmp_path / 'points')) >= 5


BAD = [
    ('metrics: [tip_error_max_m]\nbase: {}\nfoo: 1\n', 3, "unknown key 'foo'"),
    ('base: {}\ngrid:\n  scenario.duration_s: [1.0]\nmetrics: [tip_error]\n', 4,
     "unknown metric 'tip_error'"),
    ('base: {}\nzip:\n  a.b: [1, 2]\n  a.c: [1]\nmetrics: [tip_error_max_m]\n', 2,
     'not one length'),
    ('base: {}\ngrid:\n  scenario.duration_s: {linspace: [1, 2]}\nmetrics: [tip_error_max_m]\n',
     3, 'takes [start, stop, num]'),
    ('base: {}\nrandom:\n  samples: 3\n  scenario.duration_s: {triangle: [1, 2]}\n'
     'metrics: [tip_error_max_m]\n', 4, 'a distribution is one of'),
    ('base: {scenery: x.yaml}\nseeds: 2\nmetrics: [tip_error_max_m]\n', 1,
     "base: unknown key 'scenery'"),
    ('base: {}\nmetrics: [tip_error_max_m]\n', 0, 'nothing varies'),
    ('base: {}\nseeds: 0\nmetrics: [tip_error_max_m]\n', 2, 'seeds must be a whole number >= 1'),
]


@pytest.mark.parametrize(('text', 'line', 'reason'), BAD)
def test_a_bad_spec_is_refused_with_its_line_and_reason(tmp_path: Path, text: str, line: int,
                                                        reason: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(SweepError) as info:
        load_spec(path)
    where = f'{path}:{line}: ' if line else f'{path}: '
    assert str(info.value).startswith(where) and reason in str(info.value), str(info.value)


def test_a_point_the_parameter_files_refuse_names_the_spec_line_before_any_run(
        tmp_path: Path) -> None:
    path = write(tmp_path, """base:
  scenario: experiment_1kN.yaml
grid:
  scenario.duration_s: [0.5]
  controller.computed_torque.kd: [[89.44, 89.44, 89.44], [-1.0, -1.0, -1.0]]
  controller.computed_torque.kq: [[1.0, 1.0, 1.0]]
metrics: [tip_error_max_m]
""")
    spec = load_spec(path)
    with pytest.raises(SweepError, match=r'spec.yaml:6: point 0 .*kq'):
        check_points(spec, expand(spec, 1), tmp_path / 'points')
    seeded = write(tmp_path, 'base: {scenario: experiment_1kN.yaml}\nseeds: 3\n'
                             'metrics: [tip_error_max_m]\n', 'seeded.yaml')
    spec = load_spec(seeded)
    with pytest.raises(SweepError, match=r'seeded.yaml:2: seeds: .*\(pulse\) takes no seed'):
        check_points(spec, expand(spec, 1), tmp_path / 'points')


def test_points_and_seeds_depend_on_the_spec_and_entropy_alone(tmp_path: Path) -> None:
    path = write(tmp_path, """base: {scenario: paper_simulation.yaml}
grid:
  scenario.duration_s: [0.5, 1.0]
random:
  samples: 50
  scenario.disturbance.magnitude_n: {uniform: [100.0, 900.0]}
  controller.model.mass_scale: {loguniform: [0.5, 2.0]}
seeds: 3
metrics: [tip_error_max_m]
""")
    spec = load_spec(path)
    points = expand(spec, 99)
    assert len(points) == 2 * 50 * 3 and [p.index for p in points] == list(range(300))
    assert [(p.values, p.seed) for p in points] == [(p.values, p.seed) for p in expand(spec, 99)]
    assert [p.seed for p in points] != [p.seed for p in expand(spec, 100)]
    assert len({p.seed for p in points}) == 300, 'every run its own seed'
    assert all(points[3 * i].values == points[3 * i + r].values for i in range(100)
               for r in range(3)), 'the repeats of a point share its values'
    push = np.array([p.values['scenario.disturbance.magnitude_n'] for p in points[::3]])
    scale = np.array([p.values['controller.model.mass_scale'] for p in points[::3]])
    assert push.min() >= 100 and push.max() < 900 and 0.5 <= scale.min() and scale.max() < 2
    assert np.array_equal(push[:50], push[50:]), 'the samples are one axis, crossed with grid'


def test_whole_numbers_take_the_type_the_base_files_give_them(tmp_path: Path) -> None:
    """The nodes refuse 1000 for a double parameter: a point's whole numbers are written
    as the decimals the base files give the key, and one for a key the base files do not
    give is refused with its line (its type is not known)."""
    path = write(tmp_path, """base: {scenario: experiment_1kN.yaml, law: computed_torque}
grid:
  scenario.duration_s: [1]
  controller.computed_torque.kp: [[1000, 1000, 1000]]
metrics: [tip_error_max_m]
""")
    spec = load_spec(path)
    ((point, _),) = check_points(spec, expand(spec, 1), tmp_path / 'points')
    assert point.values == {'scenario.duration_s': 1.0,
                            'controller.computed_torque.kp': [1000.0, 1000.0, 1000.0]}
    assert isinstance(point.values['scenario.duration_s'], float)
    assert all(isinstance(v, float) for v in point.values['controller.computed_torque.kp'])
    assert 'duration_s: 1.0' in (tmp_path / 'points' / '00000.yaml').read_text()
    unknown = write(tmp_path, 'base: {scenario: experiment_1kN.yaml}\ngrid:\n'
                              '  scenario.disturbance.amplitude_n: [5]\n'
                              'metrics: [tip_error_max_m]\n', 'unknown.yaml')
    spec = load_spec(unknown)
    with pytest.raises(SweepError, match=r'unknown.yaml:3: scenario.disturbance.amplitude_n: '
                                         r'the base files give it no value'):
        check_points(spec, expand(spec, 1), tmp_path / 'points')


@pytest.mark.slow
def test_ctrl_c_keeps_the_finished_rows_and_the_rerun_goes_on(tmp_path: Path) -> None:
    """SIGINT to a running `engraver sweep` once its first row is written: exit 130 with
    the rows kept; the same command then runs the rest, each point once. On one worker the
    points run in order: two short ones, then one of 20 s (seconds of CPU), which the
    signal finds running however loaded the machine is."""
    spec = write(tmp_path, """name: stopped
base: {scenario: experiment_1kN.yaml, law: computed_torque}
seed: 5
zip:
  scenario.duration_s: [0.3, 0.3, 20.0]
  scenario.disturbance.magnitude_n: [0.0, 500.0, 1000.0]
metrics: [peak_deviation_m]
""")
    out = tmp_path / 'out'
    command = [sys.executable, '-m', 'engraver_ros.cli', 'sweep', str(spec), '--out', str(out),
               '--quiet']
    # what this process passes on to the sweep: a Ctrl-C that stops it (reported if not)
    disposition = (signal.getsignal(signal.SIGINT), signal.pthread_sigmask(signal.SIG_BLOCK, []))

    def default_sigint() -> None:  # as a terminal's shell starts a command
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

    proc = subprocess.Popen([*command, '--workers', '1'], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    csv_path = out / 'results.csv'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and not (
            csv_path.exists() and len(csv_path.read_text().splitlines()) >= 2):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, (stderr, 'SIGINT here', disposition)
    assert 'interrupted: the finished rows are kept' in stderr
    kept = pq.read_table(out / 'results.parquet').to_pylist()
    assert 1 <= len(kept) < 3 and 2 not in {int(r['point']) for r in kept}
    # killed (SIGKILL: no handler runs) while its 20 s point runs: its worker processes
    # end with it, and the table holds the rows finished before
    killed = subprocess.Popen([*command, '--workers', '1'], cwd=REPO,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and killed.poll() is None and (
            len(pq.read_table(out / 'results.parquet')) < 2 or len(descendants(killed.pid)) < 2):
        time.sleep(0.05)
    workers = descendants(killed.pid)
    killed.kill()
    killed.wait(timeout=30)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and any(alive(pid) for pid in workers):
        time.sleep(0.1)
    assert workers and not any(alive(pid) for pid in workers), 'workers left running'
    before = pq.read_table(out / 'results.parquet').to_pylist()
    assert sorted(int(r['point']) for r in before) == [0, 1]
    again = subprocess.run([*command, '--workers', '2'], cwd=REPO, capture_output=True,
                           text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert '3 points, 1 run now' in again.stdout
    table = pq.read_table(out / 'results.parquet').to_pylist()
    assert sorted(int(r['point']) for r in table) == list(range(3))
    assert all(same(a, b) for a, b in zip(table, kept, strict=False)), \
        'the rows before the stop, as they were'
