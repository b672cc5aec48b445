"""sweeps.report on synthetic sweep folders: metrics known in closed form of two parameters
plus seed noise of known bounds, checked against the report's table, Pareto front and PNGs
(no Dask, no ROS, no runs)."""

from __future__ import annotations

import itertools
import json
import math
import re
import statistics
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from matplotlib.image import imread

from engraver_ros.sweeps.report import (
    ParamAxis,
    ReportResult,
    param_axis,
    pareto_mask,
    sweep_report,
)
from engraver_ros.sweeps.spec import SweepError

KP = 'controller.computed_torque.kp'
MAG = 'scenario.disturbance.magnitude_n'
ERR, FORCE, RECOVERY = 'settled_tip_error_max_m', 'rod_force_peak_n', 'recovery_time_s'
KPS = (1000.0, 2000.0, 4000.0)
MAGS = (0.0, 500.0, 1000.0)
SEEDS = (101, 102, 103, 104, 105)
NOISE_M, NOISE_N = 2e-5, 30.0
"""Bounds of the seed noise [m], [N]."""
FAILED = (2000.0, 500.0, 103)
"""(kp, magnitude, seed) of the one failed run of an otherwise ok combination."""
ALL_FAILED = (4000.0, 1000.0)
"""The combination whose every run failed."""
MISSING = (1000.0, 0.0, 101)
"""An ok run without the settled error (NaN)."""
JUNK_M, JUNK_N = 1e-9, 1e9
"""[m], [N] the failed rows' metrics: finite, and on the Pareto front if counted."""
PNG_SHAPE = (500, 800)
"""[px] rows, columns: FIGSIZE_IN at DPI."""


def error_clean_m(kp: float, mag: float) -> float:
    """The settled error without noise [m]: rises with kp and with the push."""
    return 1e-7 * kp + 2e-6 * mag


def force_clean_n(kp: float, mag: float) -> float:
    """The rod force without noise [N]: falls with kp, rises with the push (a trade-off)."""
    return 5000.0 - 0.5 * kp + 0.8 * mag


def error_m(kp: float, mag: float, seed: int) -> float:
    """The settled error [m]: the closed form plus a seed's noise within NOISE_M."""
    return error_clean_m(kp, mag) + NOISE_M * math.sin(1.7 * seed + 0.3)


def force_n(kp: float, mag: float, seed: int) -> float:
    """The rod force [N]: the closed form plus a seed's noise within NOISE_N."""
    return force_clean_n(kp, mag) + NOISE_N * math.cos(2.3 * seed)


def fails(kp: float, mag: float, seed: int) -> bool:
    return (kp, mag, seed) == FAILED or (kp, mag) == ALL_FAILED


def synthetic_rows() -> list[dict[str, Any]]:
    """A result row per (kp, magnitude, seed), as run_point writes them."""
    rows = []
    for point, (kp, mag, seed) in enumerate(itertools.product(KPS, MAGS, SEEDS)):
        bad = fails(kp, mag, seed)
        err = math.nan if (kp, mag, seed) == MISSING else error_m(kp, mag, seed)
        rows.append({'point': point, f'param.{KP}': [kp, kp, kp], f'param.{MAG}': mag,
                     'seed': seed, f'metric.{ERR}': JUNK_M if bad else err,
                     f'metric.{FORCE}': -JUNK_N if bad else force_n(kp, mag, seed),
                     f'metric.{RECOVERY}': math.nan, 'status': 'error' if bad else 'ok',
                     'error': f'PlantDivergedError: diverged at point {point}' if bad else '',
                     'missing': RECOVERY, 'wall_s': 1.0, 'version': '0.0.0',
                     'spec_sha256': 'ab' * 32})
    return rows


def write_folder(folder: Path, rows: list[dict[str, Any]], parameters: list[str],
                 metrics: list[str], seeds: int) -> Path:
    """A sweep folder: its record and its Parquet table."""
    folder.mkdir(parents=True)
    record = {'name': folder.name, 'spec': 'spec.yaml', 'spec_sha256': 'ab' * 32,
              'parameters': parameters, 'seeds': seeds, 'samples': 0, 'metrics': metrics,
              'entropy': 1, 'points': len(rows)}
    (folder / 'sweep.json').write_text(json.dumps(record))
    pq.write_table(pa.Table.from_pylist(rows), folder / 'results.parquet')
    return folder


@pytest.fixture(scope='module')
def two(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, ReportResult]:
    """The two-parameter sweep, reported once with the defaults."""
    folder = write_folder(tmp_path_factory.mktemp('sweeps') / 'two', synthetic_rows(),
                          [KP, MAG], [ERR, FORCE, RECOVERY], len(SEEDS))
    return folder, sweep_report(folder)


def parse_table(text: str) -> tuple[list[str], list[list[str]]]:
    """The markdown table's header and rows."""
    lines = [ln for ln in text.splitlines() if ln.startswith('|')]
    cells = [[c.strip() for c in ln.strip('|').split(' | ')] for ln in lines]
    return cells[0], cells[2:]


def parse_cell(cell: str) -> tuple[float, float, float]:
    """median (min..max) -> the three numbers (NaN for -)."""
    if cell == '-':
        return math.nan, math.nan, math.nan
    match = re.fullmatch(r'(\S+) \((\S+?)\.\.(\S+)\)', cell)
    assert match, cell
    median, low, high = (float(g) for g in match.groups())
    return median, low, high


def expected(kp: float, mag: float, seeds: tuple[int, ...] = SEEDS
             ) -> dict[str, list[float]]:
    """The closed form's values of a combination's ok runs, in the shown units (mm, N)."""
    ok = [s for s in seeds if not fails(kp, mag, s)]
    return {ERR: [1e3 * error_m(kp, mag, s) for s in ok if (kp, mag, s) != MISSING],
            FORCE: [force_n(kp, mag, s) for s in ok]}


def close(a: float, b: float) -> bool:
    """Equal to the table's four significant digits."""
    return math.isclose(a, b, rel_tol=1e-3, abs_tol=1e-9)


def test_table_medians_are_the_closed_forms(two: tuple[Path, ReportResult]) -> None:
    result = two[1]
    header, rows = parse_table(result.markdown.read_text())
    assert header == ['#', KP, MAG, f'{ERR} [mm]: median (min..max)',
                      f'{FORCE} [N]: median (min..max)', f'{RECOVERY} [s]: median (min..max)',
                      'ok', 'error']
    assert len(rows) == len(KPS) * len(MAGS)
    seen = set()
    for row in rows:
        kp_list, mag = json.loads(row[1]), float(row[2])
        assert kp_list == [kp_list[0]] * 3
        kp = float(kp_list[0])
        seen.add((kp, mag))
        want = expected(kp, mag)
        for col, name in ((3, ERR), (4, FORCE)):
            got = parse_cell(row[col])
            if not want[name]:
                assert row[col] == '-'
                continue
            assert close(got[0], statistics.median(want[name]))
            assert close(got[1], min(want[name])) and close(got[2], max(want[name]))
        # the median lies within the noise's bounds of the noiseless closed form
        if want[FORCE]:
            assert abs(parse_cell(row[4])[0] - force_clean_n(kp, mag)) <= NOISE_N * 1.001
            assert abs(parse_cell(row[3])[0] - 1e3 * error_clean_m(kp, mag)) \
                <= 1e3 * NOISE_M * 1.001
        assert row[5] == '-'  # recovery_time_s: NaN in every row
        n_err = sum(fails(kp, mag, s) for s in SEEDS)
        assert (int(row[6]), int(row[7])) == (len(SEEDS) - n_err, n_err)
    assert seen == set(itertools.product(KPS, MAGS))


def test_error_rows_are_counted_and_listed(two: tuple[Path, ReportResult]) -> None:
    text = two[1].markdown.read_text()
    assert '45 rows (39 ok, 6 error)' in text
    errors = text.split('## Errors', 1)[1].split('##', 1)[0]
    listed = [ln for ln in errors.splitlines() if ln.startswith('- #')]
    assert len(listed) == 2
    failed_point = list(itertools.product(KPS, MAGS, SEEDS)).index(FAILED)
    assert any(f'1 error row(s); the first, point {failed_point} (seed 103): '
               f'PlantDivergedError: diverged at point {failed_point}' in ln for ln in listed)
    assert any('5 error row(s)' in ln for ln in listed)


def test_pareto_front_is_the_brute_force_one(two: tuple[Path, ReportResult]) -> None:
    result = two[1]
    medians = {}
    for kp, mag in itertools.product(KPS, MAGS):
        want = expected(kp, mag)
        if want[ERR] and want[FORCE]:
            medians[(kp, mag)] = (statistics.median(want[ERR]), statistics.median(want[FORCE]))
    front = {c for c, (a, b) in medians.items()
             if not any(a2 <= a and b2 <= b and (a2 < a or b2 < b)
                        for a2, b2 in medians.values())}
    got = [(float(v[KP][0]), float(v[MAG])) for v in result.pareto_front]
    assert set(got) == front and len(got) == len(front) >= 2
    assert [medians[c][0] for c in got] == sorted(medians[c][0] for c in got)
    assert ALL_FAILED not in got
    section = result.markdown.read_text().split('## Pareto front', 1)[1]
    assert len([ln for ln in section.splitlines() if ln.startswith('- #')]) == len(front)


def test_figures_are_png_files(two: tuple[Path, ReportResult]) -> None:
    folder, result = two
    assert result.folder == folder / 'report'
    assert len(result.figures) == 3 * 2 and len(result.heatmaps) == 3
    assert result.pareto is not None
    assert {p.name for p in result.figures} >= {f'{ERR}__vs__{KP}.png', f'{FORCE}__vs__{MAG}.png'}
    assert result.heatmaps[0].name == f'{ERR}__heatmap__{KP}__{MAG}.png'
    for path in result.files:
        assert path.parent == result.folder and path.exists()
    for path in result.files[1:]:
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        assert imread(path).shape[:2] == PNG_SHAPE


def test_pareto_mask_is_the_brute_force_set() -> None:
    rng = np.random.default_rng(7)
    for n in (1, 2, 5, 40):
        a = rng.integers(0, 6, n).astype(float)  # whole numbers: ties and equal points
        b = rng.integers(0, 6, n).astype(float)
        brute = [not any(a[j] <= a[i] and b[j] <= b[i] and (a[j] < a[i] or b[j] < b[i])
                         for j in range(n)) for i in range(n)]
        assert pareto_mask(a, b).tolist() == brute


def test_parameter_axes() -> None:
    equal = param_axis(KP, [[4e3] * 3, [1e3] * 3, [4e3] * 3])
    assert equal.pos == (1e3, 4e3) and equal.ticks is None and 'first entry' in equal.label
    unequal = param_axis(KP, [[2.0, 1.0, 1.0], [1.0, 5.0, 5.0], [1.0, 2.0, 3.0]])
    assert unequal.keys == ((1.0, 2.0, 3.0), (1.0, 5.0, 5.0), (2.0, 1.0, 1.0))
    assert unequal.pos == (0.0, 1.0, 2.0) and unequal.ticks == ('[1, 2, 3]', '[1, 5, 5]',
                                                                '[2, 1, 1]')
    law = param_axis('controller.law', ['pid', 'computed_torque', 'pid'])
    assert law == ParamAxis('controller.law', ('computed_torque', 'pid'), (0.0, 1.0),
                            ('computed_torque', 'pid'), 'controller.law (categories)')
    assert param_axis('x', [1, 10.0, 100, 3]).log and not param_axis('x', [1, 2, 3]).log


def test_three_parameters_strings_and_unequal_lists(tmp_path: Path) -> None:
    rows = []
    laws, gains = ('pid', 'computed_torque'), ([1.0, 2.0, 3.0], [3.0, 2.0, 1.0])
    for point, (law, kp, mag) in enumerate(itertools.product(laws, gains, MAGS)):
        rows.append({'point': point, 'param.controller.law': law, f'param.{KP}': kp,
                     f'param.{MAG}': mag, 'seed': None, f'metric.{FORCE}': mag + kp[0],
                     'status': 'ok', 'error': ''})
    folder = write_folder(tmp_path / 'three', rows, ['controller.law', KP, MAG], [FORCE], 0)
    result = sweep_report(folder, x='controller.law', y=MAG, out=tmp_path / 'out')
    assert result.folder == tmp_path / 'out' and result.pareto is None
    assert len(result.figures) == 1 and len(result.heatmaps) == 1
    for path in (*result.figures, *result.heatmaps):
        assert imread(path).shape[:2] == PNG_SHAPE
    header, table = parse_table(result.markdown.read_text())
    assert len(table) == 12 and header[1:4] == ['controller.law', KP, MAG]
    want = {(r['param.controller.law'], tuple(r[f'param.{KP}']), r[f'param.{MAG}']):
            r[f'metric.{FORCE}'] for r in rows}
    for row in table:
        value = want[(row[1], tuple(float(v) for v in json.loads(row[2])), float(row[3]))]
        assert parse_cell(row[4]) == (value, value, value)


def test_one_parameter_makes_no_heat_map(tmp_path: Path) -> None:
    rows = [{'point': i, f'param.{MAG}': m, 'seed': 1, f'metric.{ERR}': 1e-3 * m,
             f'metric.{FORCE}': 1.0, 'status': 'ok', 'error': ''} for i, m in enumerate(MAGS)]
    folder = write_folder(tmp_path / 'one', rows, [MAG], [ERR, FORCE], 1)
    result = sweep_report(folder, metric=ERR)
    assert result.heatmaps == () and len(result.figures) == 1 and result.pareto is not None
    assert imread(result.figures[0]).shape[:2] == PNG_SHAPE


def test_bad_input_names_the_file_or_the_name(two: tuple[Path, ReportResult],
                                               tmp_path: Path) -> None:
    folder = two[0]
    with pytest.raises(SweepError, match='no such sweep folder') as err:
        sweep_report(tmp_path / 'nowhere')
    assert str(tmp_path / 'nowhere') in str(err.value)
    (tmp_path / 'empty').mkdir()
    with pytest.raises(SweepError, match=re.escape(str(tmp_path / 'empty' / 'sweep.json'))):
        sweep_report(tmp_path / 'empty')
    (tmp_path / 'empty' / 'sweep.json').write_text((folder / 'sweep.json').read_text())
    with pytest.raises(SweepError, match='results.parquet: no result table'):
        sweep_report(tmp_path / 'empty')
    (tmp_path / 'empty' / 'results.parquet').write_bytes(b'not parquet')
    with pytest.raises(SweepError, match='results.parquet: unreadable result table'):
        sweep_report(tmp_path / 'empty')
    with pytest.raises(SweepError, match=r"sweep.json: the sweep keeps no metric 'no_such_m' "
                                         r'\(and no metric has that name\)'):
        sweep_report(folder, metric='no_such_m')
    with pytest.raises(SweepError, match="keeps no metric 'tool_axis_max_rad'; it keeps"):
        sweep_report(folder, pareto=(ERR, 'tool_axis_max_rad'))
    with pytest.raises(SweepError, match="varies no parameter 'controller.nope'"):
        sweep_report(folder, x='controller.nope')
    with pytest.raises(SweepError, match='two different'):
        sweep_report(folder, x=KP, y=KP)
    with pytest.raises(SweepError, match='two different metrics'):
        sweep_report(folder, pareto=(ERR, ERR))
