"""Section 3c of docs/results.md: computed torque's default gains, chosen from the gain
sweep (``config/sweeps/ct_gains.yaml``: the paper's circle entered from rest, the paper's
random push, Kp x Kd, three seeds).

The rule (:func:`choose_gains`), on each (Kp, Kd)'s medians over its seeds:

- every commanded rod force within ``rod_force_max_n`` and every rod rate within
  ``rod_velocity_max_m_s`` over the whole run, the approach included;
- the sampled loop stable with a gain margin of at least :data:`DELAYED_MARGIN_MIN` with
  every command :data:`~engraver_ros.sweeps.metrics.LATE_COMMAND_S` late (a realtime
  plant applies a late controller's command when it comes; lockstep has no such delay):
  the gains, or for computed torque the model's masses, may be off by that factor;
- of those, the smallest largest tip error after the approach (``settle_s`` on); a tie
  goes to the smaller Kd.
"""

from __future__ import annotations

import math
import shutil
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core import MachineParams
from ..paths import config_file
from ..sweeps.metrics import LATE_COMMAND_S

__all__ = ['DELAYED_MARGIN_MIN', 'GAIN_SWEEP', 'GainPoint', 'choose_gains', 'gain_points',
           'gain_section', 'run_gain_sweep']

#: The gain sweep's spec (a file of the config folder).
GAIN_SWEEP = 'sweeps/ct_gains.yaml'
#: Smallest gain margin with the commands late a default may have [-] (6 dB, the
#: classical minimum).
DELAYED_MARGIN_MIN = 2.0
#: The sweep's parameters: the rods' Kp [1/s^2] and Kd [1/s] (computed torque's).
KP, KD = 'param.controller.computed_torque.kp', 'param.controller.computed_torque.kd'
#: The metrics the rule and the table read (medians over the seeds).
FIGURES = ('settled_tip_error_max_m', 'settled_tip_error_rms_m', 'tip_error_max_m',
           'rod_force_peak_n', 'rod_rate_peak_m_s', 'rod_force_rate_peak_n_s',
           'loop_radius', 'gain_margin', 'delayed_gain_margin')


@dataclass(frozen=True)
class GainPoint:
    """One (Kp, Kd) of the sweep: its medians over the seeds and why the rule refuses it."""

    kp: float
    """[1/s^2], every rod."""
    kd: float
    """[1/s], every rod."""
    seeds: int
    figures: dict[str, float]
    """Each of :data:`FIGURES`' median over the seeds (NaN where a seed failed)."""
    refused: tuple[str, ...] = ()
    """The rule's reasons against it (empty: admissible)."""

    @property
    def damping(self) -> float:
        """Kd / (2 sqrt(Kp)) [-]."""
        return self.kd / (2.0 * math.sqrt(self.kp))


def _same(values: Any, what: str) -> float:
    """The one value a per-rod gain list holds (the study sets the rods alike)."""
    items = [float(v) for v in values]
    if len(set(items)) != 1:
        raise ValueError(f'{what} differs between the rods: {items}')
    return items[0]


def _refusals(figures: dict[str, float], machine: MachineParams) -> tuple[str, ...]:
    """The rule's reasons against one point's medians."""
    out = []
    if not math.isfinite(figures['settled_tip_error_max_m']):
        out.append('no settled tip error (the run ended before settle_s)')
    if not figures['rod_force_peak_n'] < machine.rod_force_max_n:  # at it: clipped
        out.append(f'rod force {figures["rod_force_peak_n"]:.0f} N reaches the '
                   f'{machine.rod_force_max_n:g} N limit')
    if not figures['rod_rate_peak_m_s'] <= machine.rod_velocity_max_m_s:
        out.append(f'rod rate {figures["rod_rate_peak_m_s"]:.3f} m/s over the '
                   f'{machine.rod_velocity_max_m_s:g} m/s limit')
    if not figures['delayed_gain_margin'] >= DELAYED_MARGIN_MIN:
        out.append(f'gain margin {figures["delayed_gain_margin"]:.2f} with the commands '
                   f'{LATE_COMMAND_S * 1e3:g} ms late, below {DELAYED_MARGIN_MIN:g}')
    return tuple(out)


def gain_points(folder: str | Path, machine: MachineParams, law: str = 'computed_torque'
                ) -> list[GainPoint]:
    """Each (Kp, Kd) of ``law`` in a finished gain sweep's table, with the rule's verdict
    (the gains' units are the law's: 1/s^2 and 1/s for computed torque, N/m and N s/m for
    the PD laws).

    Raises:
        ValueError: the table lacks a figure, a point failed, or a gain differs per rod.
    """
    import pyarrow.parquet as pq

    kp_key, kd_key = f'param.controller.{law}.kp', f'param.controller.{law}.kd'
    rows = pq.read_table(Path(folder) / 'results.parquet').to_pylist()
    groups: dict[tuple[float, float], list[dict[str, Any]]] = {}
    for row in rows:
        if row['status'] != 'ok':
            raise ValueError(f'point {row["point"]} failed: {row["error"]}')
        try:
            key = (_same(row[kp_key], 'kp'), _same(row[kd_key], 'kd'))
        except KeyError as err:
            raise ValueError(f'{folder}: the table varies no {err} gain') from err
        groups.setdefault(key, []).append(row)
    points = []
    for (kp, kd), group in sorted(groups.items()):
        try:
            figures = {m: statistics.median(r[f'metric.{m}'] for r in group) for m in FIGURES}
        except KeyError as err:
            raise ValueError(f'{folder}: the table has no metric {err}') from err
        points.append(GainPoint(kp, kd, len(group), figures, _refusals(figures, machine)))
    return points


def choose_gains(points: list[GainPoint]) -> GainPoint:
    """The admissible point with the smallest settled max tip error (ties: smaller Kd).

    Raises:
        ValueError: no point is admissible.
    """
    admissible = [p for p in points if not p.refused]
    if not admissible:
        raise ValueError('no (Kp, Kd) of the gain sweep meets the rule: '
                         + '; '.join(f'{p.kp:g}, {p.kd:g}: {p.refused[0]}' for p in points))
    return min(admissible, key=_order)


def _order(p: GainPoint) -> tuple[bool, float, float]:
    """Smaller settled max tip error first (a NaN last), then smaller Kd."""
    error = p.figures['settled_tip_error_max_m']
    return (math.isnan(error), 0.0 if math.isnan(error) else error, p.kd)


def run_gain_sweep(folder: str | Path) -> Path:
    """Run (or finish) the gain sweep into ``folder`` on a local cluster; its folder."""
    from ..sweeps.engine import run_sweep

    return run_sweep(config_file(GAIN_SWEEP), out=folder, progress=sys.stderr).folder


def _row(p: GainPoint, mark: str = '') -> str:
    f = p.figures
    return (f'| {mark}{p.kp:g}{mark} | {mark}{p.kd:g}{mark} | {p.damping:.2f} | '
            f'{f["settled_tip_error_max_m"] * 1e3:.2f} | {f["settled_tip_error_rms_m"] * 1e3:.2f} |'
            f' {f["rod_force_peak_n"]:.0f} | {f["rod_rate_peak_m_s"]:.3f} | '
            f'{f["rod_force_rate_peak_n_s"] * 1e-3:.0f} | {f["loop_radius"]:.4f} | '
            f'{f["gain_margin"]:.2f} | {f["delayed_gain_margin"]:.2f} | '
            f'{"yes" if not p.refused else p.refused[0]} |')


def gain_section(folder: str | Path, machine: MachineParams, figures: Path) -> list[str]:
    """Section 3c: the rule, the best Kd of each Kp, the heat map, the choice."""
    from ..sweeps.report import sweep_report

    points = gain_points(folder, machine)
    chosen = choose_gains(points)
    report = sweep_report(folder, metric='settled_tip_error_max_m', x=KP[len('param.'):],
                          y=KD[len('param.'):], out=Path(folder) / 'report')
    heat = figures / 'ct_gains_settled_error_heatmap.png'
    shutil.copyfile(report.heatmaps[0], heat)
    by_kp: dict[float, list[GainPoint]] = {}
    for p in points:
        by_kp.setdefault(p.kp, []).append(p)
    lines = [
        "### 3c. Computed torque's default gains, from a gain sweep",
        '',
        f'`engraver sweep config/{GAIN_SWEEP}`: the paper\'s circle and random push, but '
        'entered from rest (the reference blends from home into the circle over 1.5 s, '
        '`config/sweeps/ramp_in.yaml`, as a part program\'s approach would), so that the '
        f'limits hold over the whole run; Kp x Kd, {points[0].seeds} seeds each, '
        f'{sum(p.seeds for p in points)} runs of the one-process loop (bit for bit the '
        "graph's). The rule, on each pair's medians over the seeds: every rod force within "
        f'{machine.rod_force_max_n:g} N and every rod rate within '
        f'{machine.rod_velocity_max_m_s:g} m/s over the whole run; the sampled loop at 1 kHz '
        f'stable with a gain margin of at least {DELAYED_MARGIN_MIN:g} (6 dB) with every '
        f'command {LATE_COMMAND_S * 1e3:g} ms late ({LATE_COMMAND_S * 1e3:g} periods at 1 kHz: the '
        'realtime graph\'s p99 latency from a state to its command on this 2-core host, '
        'docs/graph.md; for computed torque the margin is also the factor the model\'s '
        'masses may be off by); of those, the smallest largest tip error after 3 s '
        '(`engraver_ros/studies/gains.py`).',
        '',
        'Each Kp\'s admissible Kd with the smallest error (or, when none is admissible, '
        'its smallest error with the first reason against it); the chosen pair in bold:',
        '',
        '| Kp [1/s²] | Kd [1/s] | damping | max error after 3 s [mm] | RMS after 3 s [mm] | '
        'rod force peak [N] | rod rate peak [m/s] | peak dF/dt [kN/s] | loop radius | '
        f'gain margin | gain margin, {LATE_COMMAND_S * 1e3:g} ms late | admissible |',
        '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |',
    ]
    for _, group in sorted(by_kp.items()):
        ok = [p for p in group if not p.refused]
        best = min(ok or group, key=_order)
        lines.append(_row(best, '**' if best == chosen else ''))
    lines += [
        '',
        f'![settled max tip error over Kp and Kd](figures/{heat.name})',
        '',
        f'Chosen: **Kp = {chosen.kp:g} 1/s², Kd = {chosen.kd:g} 1/s** (ωn = '
        f'{math.sqrt(chosen.kp):.1f} rad/s, damping {chosen.damping:.2f}): '
        f'{chosen.figures["settled_tip_error_max_m"] * 1e3:.2f} mm max after 3 s under the '
        'push, the default config/computed_torque.yaml ships. Stiffer pairs hold the '
        'circle closer still but leave less than the margin once the commands are late.',
        '',
    ]
    return lines
