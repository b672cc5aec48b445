"""The text report of a run's metrics and ``engraver analyze``'s files (metrics.json, figures)."""

from __future__ import annotations

import json
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .engraving import run_engraving, surface_raster
from .metrics import DEFAULT_BAND_M, analyze_run, check_settings
from .series import AXES, RunData, load_run

__all__ = ['AnalysisResult', 'analysis_dir', 'analyze_bag', 'bench_analysis', 'format_metrics']


def _num(value: Any, scale: float = 1.0, fmt: str = '.3f', none: str = '-') -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return none
    return format(float(value) * scale, fmt)


def _span(r: dict[str, float] | None, unit: str, scale: float, fmt: str,
          signed: bool = True) -> str:
    if r is None:
        return '-'
    lo, hi = r[f'min_{unit}'] * scale, r[f'max_{unit}'] * scale
    sign = '+' if signed else ''
    return f'{lo:{sign}{fmt}} .. {hi:{sign}{fmt}}'


def format_metrics(metrics: dict[str, Any]) -> str:
    """A readable multi-line table of analyze_run()'s metrics (mm, N, kN/s, ms)."""
    m = metrics
    lines = [f'bag        {m["bag"]}',
             f'run        law {m["law"] or "?"}, scenario {m["scenario"] or "?"}, mode '
             f'{m["mode"] or "?"}, seed {m["seed"] or "-"}, rate {_num(m["rate_hz"], 1, "g")} Hz',
             f'samples    {m["samples"]} ({m["start_s"]:.3f} .. {m["end_s"]:.3f} s)',
             '',
             f'tip error [mm]      whole run: max       min       RMS   | after '
             f'{m["settle_s"]:g} s: max       min       RMS']
    for name in (*AXES, 'norm'):
        e = m['tip_error'][name]
        lines.append(f'  {name:<4}{"":16}{e["max_m"] * 1e3:10.3f}{e["min_m"] * 1e3:10.3f}'
                     f'{e["rms_m"] * 1e3:10.3f}   |{"":11}{e["settled_max_m"] * 1e3:10.3f}'
                     f'{e["settled_min_m"] * 1e3:10.3f}{e["settled_rms_m"] * 1e3:10.3f}')
    conv = m['convergence_time_s']
    lines.append(f'convergence (error norm within {m["band_m"] * 1e3:g} mm to the end): '
                 f'{"never" if conv is None else f"{conv:.3f} s"}')
    lines += ['', 'rod force, commanded     min [N]     max [N]   peak rate [kN/s]  at [s]']
    for name, r in m['rod_forces'].items():
        lines.append(f'  {name:<20}{r["min_n"]:12.2f}{r["max_n"]:12.2f}'
                     f'{_num(r["peak_rate_n_s"], 1e-3, ".3f"):>19}'
                     f'{_num(r["peak_rate_time_s"], 1, ".3f"):>8}')
    d = m['disturbance']
    lines.append('')
    if d is None:
        lines.append('disturbance: none in /disturbance/applied')
    else:
        lines.append(f'disturbance: {d["pulses"]} push(es), {d["start_s"]:.3f} .. '
                     f'{d["end_s"]:.3f} s{" (to the end)" if d["lasts_to_end"] else ""}, '
                     f'peak {d["peak_force_n"]:.1f} N')
        lines.append(f'  peak deviation      {d["peak_deviation_m"] * 1e3:.3f} mm at '
                     f'{d["peak_deviation_time_s"]:.3f} s (error norm before '
                     f'{d["before_error_norm_m"] * 1e3:.3f} mm, largest change '
                     f'{d["peak_change_m"] * 1e3:.3f} mm)')
        for key, label in (('error_during', 'error during [mm]'),
                           ('error_after', 'error after [mm]')):
            spans = '   '.join(f'{a} {_span(d[key][a], "m", 1e3, ".3f")}' for a in AXES)
            lines.append(f'  {label:<20}{spans}')
        change = d['rod_force_change']
        rods = '   '.join(f'{k} {_span(v, "n", 1, ".2f")}' for k, v in change.items()
                          if k != 'all')
        lines.append(f'  rod force change    {_span(change["all"], "n", 1, ".2f")} N '
                     f'({rods})')
        rec = d['recovery_time_s']
        lines.append(f'  recovery (error norm within {d["recovery_level_m"] * 1e3:.3f} mm '
                     f'after the push): {"never" if rec is None else f"{rec:.3f} s"}')
    c = m.get('contour')
    if c is not None:
        lines += ['', f'contour error (true tip to the programmed path of {c["program"]}): '
                  f'max {c["max_m"] * 1e3:.4f} mm at {c["max_time_s"]:.3f} s (line '
                  f'{c["max_line"]}), RMS {c["rms_m"] * 1e3:.4f} mm; after {m["settle_s"]:g} '
                  f's: max {_num(c["settled_max_m"], 1e3, ".4f")} mm, RMS '
                  f'{_num(c["settled_rms_m"], 1e3, ".4f")} mm']
        worst = sorted(c['per_line'].items(), key=lambda kv: -kv[1]['max_m'])[:5]
        lines.append('  worst lines: ' + ', '.join(
            f'{line}: {v["max_m"] * 1e3:.4f} mm' for line, v in worst))
    lines += _engraving_lines(m.get('engraving'))
    tool = m.get('tool_axis')
    if tool is not None:
        lines += ['', f'tool axis error (programmed to true tool axis, tcp): max '
                  f'{tool["max_rad"] * 1e3:.4f} mrad, RMS {tool["rms_rad"] * 1e3:.4f} mrad; after '
                  f'{m["settle_s"]:g} s: max {tool["settled_max_rad"] * 1e3:.4f} mrad, RMS '
                  f'{tool["settled_rms_rad"] * 1e3:.4f} mrad']
    gantry = m.get('gantry_forces')
    if gantry is not None and m.get('kinematics') == 'tcp':
        lines.append('gantry forces (commanded): ' + ', '.join(
            f'{axis} {v["min_n"]:.1f} .. {v["max_n"]:.1f} N' for axis, v in gantry.items()))
    tm = m['timing']
    lines += ['', f'loop timing (stamps): period mean {_num(tm["period_mean_s"], 1e3)} ms, '
              f'jitter {_num(tm["period_jitter_s"], 1e3, ".4f")} ms, min '
              f'{_num(tm["period_min_s"], 1e3)} .. max {_num(tm["period_max_s"], 1e3)} ms, '
              f'{tm["missing_samples"]} missing sample(s) in {tm["gaps"]} gap(s), '
              f'{tm["out_of_order"]} out of order, {tm["unaligned_samples"]} state(s) unused, '
              f'{tm["held_commands"]} sample(s) on a held command']
    for who in ('plant', 'controller'):
        if tm[who]:
            values = ', '.join(f'{k} {v:g}' for k, v in tm[who].items())
            lines.append(f'  {who} (/diagnostics, last): {values}')
    return '\n'.join([*lines, '', *_checks(m)])


def _engraving_lines(e: dict[str, Any] | None, worst: int = 5) -> list[str]:
    """The engraving's figures: overall, then the program lines of the largest depth error."""
    if e is None:
        return []
    um = 1e6
    lines = ['', f'engraving ({e["material"]}, cells {e["cell_m"] * 1e3:g} mm; engraved minus '
             f'intended over {e["engraved_area_m2"] * 1e6:.2f} mm^2):',
             f'  depth [um]       gouge max {e["gouge_max_m"] * um:.2f}, excess max '
             f'{e["excess_max_m"] * um:.2f}, RMS {e["depth_rms_m"] * um:.2f}',
             f'  removed [mm^3]   {e["removed_m3"] * 1e9:.4f} of '
             f'{e["intended_removed_m3"] * 1e9:.4f} intended']
    if e['stations']:
        lines.append(f'  width [um]       error {e["width_error_min_m"] * um:+.2f} .. '
                     f'{e["width_error_max_m"] * um:+.2f}, RMS {e["width_error_rms_m"] * um:.2f} '
                     f'at {e["stations"]} station(s) (mean intended width '
                     f'{e["intended_width_mean_m"] * 1e3:.4f} mm; {e["widths_skipped"]} skipped '
                     'where strokes meet)')
    else:
        lines.append('  width            no station (no level stroke below the top)')
    if e['peak_force_n'] is not None:
        lines.append(f'  cutting force    peak {e["peak_force_n"]:.2f} N at '
                     f'{e["peak_force_time_s"]:.3f} s, line {e["peak_force_line"]}')
    ranked = sorted(e['per_line'].items(), key=lambda kv: -max(kv[1]['gouge_max_m'],
                                                               kv[1]['excess_max_m']))
    if ranked:
        lines.append(f'  per line (the {min(worst, len(ranked))} of largest depth error of '
                     f'{len(ranked)}; all in metrics.json):')
        for line, v in ranked[:worst]:
            width = ('-' if v['width_error_rms_m'] is None
                     else f'{v["width_error_rms_m"] * um:.2f}')
            lines.append(f'    line {line:>4}: gouge {v["gouge_max_m"] * um:.2f}, excess '
                         f'{v["excess_max_m"] * um:.2f}, RMS {v["depth_rms_m"] * um:.2f} um; '
                         f'width RMS {width} um  {v["text"]}')
    return lines + [f'  note: {n}' for n in e['notes']]


def _checks(m: dict[str, Any]) -> list[str]:
    """The rejected messages, the commands' account, fault counters, statuses, warnings."""
    rejected = '; '.join(f'{topic} ' + ', '.join(f'{k} {v}' for k, v in reasons.items())
                         for topic, reasons in m['rejected_messages'].items())
    lines = [f'messages rejected (the nodes would drop them; skipped): {m["rejected_total"]}'
             + (f' ({rejected})' if rejected else '')]
    c = m['commands']
    if c is not None:
        lines.append(f'commands: {c["received"]} received, {c["applied"]} applied by the plant '
                     f'({c["applied_late"]} late), {c["not_applied"]} not applied, '
                     f'{c["unverified"]} unverifiable (no later state); '
                     f'{c["states_without_applied_command"]} of {c["states_checked"]} '
                     'state(s) without an applied command')
    nonzero = [f'{node}.{k} {v}' for node, counters in m['faults'].items()
               for k, v in counters.items() if v]
    lines.append(f'fault counters (/diagnostics, last status): total {m["faults_total"]}'
                 + (f' ({", ".join(nonzero)})' if nonzero else ''))
    if m['node_status']:
        lines.append('last status: ' + ', '.join(f'{node} {s["level"]}'
                                                 for node, s in m['node_status'].items()))
    return lines + (m['warnings'] or ['no warnings'])


def analysis_dir(bag: str | Path) -> Path:
    """Where ``engraver analyze`` writes by default: the sibling folder ``<bag>.analysis``.

    The bag folder itself stays a clean rosbag2 bag.
    """
    path = Path(bag)
    return path.parent / f'{path.name}.analysis'


@dataclass(frozen=True)
class AnalysisResult:
    """What analyze_bag() computed and wrote."""

    metrics: dict[str, Any]
    """analyze_run()'s metrics."""
    out_dir: Path
    """Folder of the files."""
    files: list[Path]
    """metrics.json and the PNG figures, in that order."""
    run: RunData
    """The run as read from the bag."""


def _title(run: RunData) -> str:
    law = run.custom_data.get('law') or '?'
    scenario = run.custom_data.get('scenario') or '?'
    name = '' if run.path is None else f'\nbag {run.path.name}'
    return f'{law}, {scenario}{name}'


def _spans(metrics: dict[str, Any]) -> list[tuple[float, float]]:
    d = metrics['disturbance']
    return [] if d is None else [(float(a), float(b)) for a, b in d['intervals_s']]


def analyze_bag(bag: str | Path, *, settle_s: float | None = None,
                band_m: float = DEFAULT_BAND_M, out_dir: str | Path | None = None,
                figures: bool = True) -> AnalysisResult:
    """Analyze one bag and write ``metrics.json`` and the figures.

    Files, in ``out_dir`` (default ``<bag>.analysis``, a sibling of the bag folder, so the
    bag stays a clean rosbag2 folder): ``metrics.json`` (analyze_run()'s metrics, SI
    units), ``tip_error.png`` (error x, y, z against time [mm]), ``rod_forces.png``
    (F1..F3 against time [N]), ``tip_path.png`` (tip path and reference in plan view
    x-y [mm]); with a part program ``contour_error.png`` (the programmed path and the true
    tip's path coloured by its distance from it, and that distance against time [mm]);
    with a workpiece ``engraving.png`` (the engraved surface, shaded, depth coloured [mm])
    and ``engraving_deviation.png`` (engraved minus intended height [mm]); 1000 x 600 px
    each.

    Args:
        bag: Folder of the bag.
        settle_s: Start of the settled window [s]; default 3 s, or half a shorter run.
        band_m: Band of the convergence and recovery times [m].
        out_dir: Folder of the files (created).
        figures: Whether to draw the PNG figures.

    Raises:
        BagError: The bag cannot be read or lacks a needed topic.
        ValueError: ``settle_s`` or ``band_m`` is out of range.
        OSError: The files cannot be written.
    """
    check_settings(settle_s, band_m)
    run = load_run(bag)
    engraving = run_engraving(run)
    metrics = analyze_run(run, settle_s=settle_s, band_m=band_m, engraving=engraving)
    out = analysis_dir(bag) if out_dir is None else Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    target = out / 'metrics.json'
    target.write_text(json.dumps(metrics, indent=2) + '\n', encoding='utf-8')
    files = [target]
    if figures:
        files += draw_figures(run, metrics, engraving, out)
    return AnalysisResult(metrics=metrics, out_dir=out, files=files, run=run)


def draw_figures(run: RunData, metrics: dict[str, Any], engraving: Any, out: Path
                 ) -> list[Path]:
    """The figures of :func:`analyze_bag` into ``out``: the PNG files written."""
    from . import figures as draw

    title, spans = _title(run), _spans(metrics)
    files = [draw.plot_tip_error(run, out / 'tip_error.png', title=title, spans=spans),
             draw.plot_rod_forces(run, out / 'rod_forces.png', title=title, spans=spans),
             draw.plot_tip_path(run, out / 'tip_path.png', title=title)]
    if metrics.get('contour') is not None:
        from .contour import contour_error

        contour = contour_error(run)
        assert contour is not None
        files.append(draw.plot_contour_error(run, contour, out / 'contour_error.png',
                                             title=title))
    raster = None if engraving is None else surface_raster(engraving.actual, engraving.intended)
    if raster is not None:
        files.append(draw.plot_engraving_surface(raster, out / 'engraving.png', title=title))
        files.append(draw.plot_engraving_deviation(raster, out / 'engraving_deviation.png',
                                                   title=title))
    return files


def bench_analysis(bag: str | Path, *, repeat: int = 3, figures: bool = False) -> float:
    """Wall time [s] to analyze a bag: read it and compute the metrics (best of ``repeat``).

    Args:
        bag: Folder of the bag (the benchmark's is the 7 s, 1 kHz paper run).
        repeat: Repetitions; the fastest counts.
        figures: Also draw the three figures (into a temporary folder).

    Raises:
        ValueError: ``repeat`` < 1.
        BagError: The bag cannot be read.
    """
    if repeat < 1:
        raise ValueError(f'repeat must be >= 1, got {repeat}')
    best = math.inf
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix='engraver-bench-') as tmp:
            t0 = time.perf_counter()
            if figures:
                analyze_bag(bag, out_dir=tmp)
            else:
                analyze_run(load_run(bag))
            best = min(best, time.perf_counter() - t0)
    return best
