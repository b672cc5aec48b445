"""The computed-torque gain rule (studies/gains.py) on hand-made sweep tables."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from engraver_ros.core import MachineParams
from engraver_ros.studies.gains import DELAYED_MARGIN_MIN, FIGURES, choose_gains, gain_points

MACHINE = MachineParams()


def row(point: int, kp: float, kd: float, **figures: float) -> dict[str, Any]:
    base = {'settled_tip_error_max_m': 0.01, 'settled_tip_error_rms_m': 0.005,
            'tip_error_max_m': 0.01, 'rod_force_peak_n': 1000.0, 'rod_rate_peak_m_s': 0.1,
            'rod_force_rate_peak_n_s': 1e5, 'loop_radius': 0.95, 'gain_margin': 10.0,
            'delayed_gain_margin': 5.0, **figures}
    return {'point': point, 'param.controller.computed_torque.kp': [kp] * 3,
            'param.controller.computed_torque.kd': [kd] * 3, 'status': 'ok', 'error': '',
            **{f'metric.{k}': v for k, v in base.items()}}


def write(folder: Path, rows: list[dict[str, Any]]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(rows), folder / 'results.parquet')
    return folder


def test_the_rule_refuses_each_limit_and_takes_the_smallest_settled_error(
        tmp_path: Path) -> None:
    limit, rate = MACHINE.rod_force_max_n, MACHINE.rod_velocity_max_m_s
    rows = [
        # (1000, 40): three seeds, medians 0.004 m error, 0.15 m/s
        row(0, 1000.0, 40.0, settled_tip_error_max_m=0.003, rod_rate_peak_m_s=0.15),
        row(1, 1000.0, 40.0, settled_tip_error_max_m=0.004, rod_rate_peak_m_s=0.1),
        row(2, 1000.0, 40.0, settled_tip_error_max_m=0.009, rod_rate_peak_m_s=0.19),
        row(3, 2000.0, 89.4, settled_tip_error_max_m=0.001, rod_force_peak_n=limit),
        row(4, 4000.0, 126.5, settled_tip_error_max_m=0.001, rod_rate_peak_m_s=rate * 1.01),
        row(5, 8000.0, 178.9, settled_tip_error_max_m=0.001,
            delayed_gain_margin=DELAYED_MARGIN_MIN * 0.99),
        row(6, 8000.0, 253.0, settled_tip_error_max_m=0.004),  # ties (1000, 40): larger Kd
        row(7, 16000.0, 253.0, settled_tip_error_max_m=float('nan')),  # a NaN: refused
    ]
    points = gain_points(write(tmp_path / 'sweep', rows), MACHINE)
    by = {(p.kp, p.kd): p for p in points}
    assert by[(1000.0, 40.0)].seeds == 3
    assert by[(1000.0, 40.0)].figures['settled_tip_error_max_m'] == 0.004
    assert by[(1000.0, 40.0)].figures['rod_rate_peak_m_s'] == 0.15
    assert by[(1000.0, 40.0)].refused == ()
    assert 'reaches the 10000 N limit' in by[(2000.0, 89.4)].refused[0]
    assert 'm/s limit' in by[(4000.0, 126.5)].refused[0]
    assert 'with the commands 5 ms late' in by[(8000.0, 178.9)].refused[0]
    assert by[(8000.0, 253.0)].refused == ()
    assert 'no settled tip error' in by[(16000.0, 253.0)].refused[0]
    assert by[(1000.0, 40.0)].damping == pytest.approx(40.0 / (2.0 * 1000.0 ** 0.5))
    chosen = choose_gains(points)
    assert (chosen.kp, chosen.kd) == (1000.0, 40.0)
    assert set(FIGURES) == set(chosen.figures)


def test_a_failed_point_or_no_admissible_pair_is_an_error(tmp_path: Path) -> None:
    failed = row(0, 1000.0, 40.0) | {'status': 'error', 'error': 'WorkspaceError: off'}
    with pytest.raises(ValueError, match='point 0 failed: WorkspaceError: off'):
        gain_points(write(tmp_path / 'a', [failed]), MACHINE)
    uneven = row(0, 1000.0, 40.0) | {'param.controller.computed_torque.kd': [40.0, 41.0, 40.0]}
    with pytest.raises(ValueError, match='kd differs between the rods'):
        gain_points(write(tmp_path / 'b', [uneven]), MACHINE)
    points = gain_points(write(tmp_path / 'c', [row(0, 1000.0, 40.0, delayed_gain_margin=1.5)]),
                         MACHINE)
    with pytest.raises(ValueError, match='no .* meets the rule: 1000, 40: gain margin 1.50'):
        choose_gains(points)


def test_another_law_s_sweep_is_read_by_its_own_gains(tmp_path: Path) -> None:
    """A PD-with-gravity sweep: its rows by controller.pd_gravity's gains; read as the
    computed-torque sweep, the table is refused for the gains it does not vary."""
    def pd_row(point: int, kp: float, kd: float, **figures: float) -> dict[str, Any]:
        out = row(point, kp, kd, **figures)
        out['param.controller.pd_gravity.kp'] = out.pop('param.controller.computed_torque.kp')
        out['param.controller.pd_gravity.kd'] = out.pop('param.controller.computed_torque.kd')
        return out

    folder = write(tmp_path / 'pd', [pd_row(0, 2000.0, 6000.0, delayed_gain_margin=1.15),
                                     pd_row(1, 128000.0, 3000.0)])
    chosen = choose_gains(gain_points(folder, MACHINE, law='pd_gravity'))
    assert (chosen.kp, chosen.kd) == (128000.0, 3000.0)
    with pytest.raises(ValueError, match='varies no .*computed_torque.kp'):
        gain_points(folder, MACHINE)
