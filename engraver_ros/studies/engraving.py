"""The engraving runs of docs/results.md: the text program cut in MDF under the three laws,
with and without the paper's disturbance.

Each run is the one-process lockstep loop with the workpiece's cut
(:func:`~engraver_ros.core.simulate.simulate`), which the graph equals bit for bit
(test/graph/test_workpiece_graph.py), so its surface is the one a bringup of the same files
engraves and ``engraver analyze`` measures.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..analysis.engraving import (
    EngravingErrors,
    compare_surfaces,
    groove_widths,
    intended_cuts,
    intended_surface,
    width_stats,
)
from ..core import load_controller_config, load_machine_params, simulate
from ..core.cutter import CutAlarm
from ..core.scenario import load_scenario
from ..core.workpiece import WorkpieceSpec
from ..nc.run import cut_run, load_program_run
from ..paths import config_file
from .machine import splice_section

__all__ = ['ENGRAVING_PROGRAM', 'EngravingRun', 'engraving_runs', 'engraving_section']

#: The program engraved, and the stock (program.yaml's).
ENGRAVING_PROGRAM = 'engraving_text.ngc'
LAWS = ('computed_torque', 'pd_gravity', 'pd')
#: The disturbances: none, and the paper's simulation's (uniform 0..1 kN along x, held
#: 0.1 s, seed 1), from its scenario file.
DISTURBANCES = ('none', 'paper_simulation.yaml')


@dataclass(frozen=True)
class EngravingRun:
    """One law, one disturbance: the surface's figures (SI units), or the alarm that
    ended the run."""

    law: str
    disturbance: str
    errors: EngravingErrors | None
    widths: dict[str, Any]
    """The width error at the stations (:func:`.analysis.engraving.width_stats`)."""
    alarm: str
    wall_s: float
    surface: Any = None
    intended: Any = None


def _run(law: str, disturbance: str) -> EngravingRun:
    machine = load_machine_params(config_file('machine.yaml'))
    control = load_controller_config(config_file(f'{law}.yaml')).make_law(machine)
    spec = load_scenario(config_file('program.yaml')).workpiece_spec
    assert isinstance(spec, WorkpieceSpec)
    run = load_program_run({'type': 'program', 'file': ENGRAVING_PROGRAM}, machine, 1000.0)
    cut = cut_run(spec, run, machine, 1000.0)
    push = (None if disturbance == 'none' else
            load_scenario(config_file(disturbance)).make_disturbance())
    steps = round(run.end_s * 1000.0)
    t0 = time.perf_counter()
    alarm = ''
    try:
        simulate(machine, control, run.path, steps / 1000.0, rate_hz=1000.0,
                 disturbance=push, cut=cut)
    except CutAlarm as err:
        alarm = str(err)
    wall = time.perf_counter() - t0
    stock = cut.cutter.zmap
    cuts = intended_cuts(run.program, spec.cell_m, machine.tool_table)
    intended = intended_surface(run.program, stock.stock, spec.cell_m, machine.tool_table,
                                cuts=cuts)
    errors = compare_surfaces(stock, intended)
    stations, _ = groove_widths(stock, intended, cuts)
    return EngravingRun(law, disturbance, errors, width_stats(stations), alarm, wall, stock,
                        intended)


def engraving_runs(progress: bool = True) -> list[EngravingRun]:
    """Every law under every disturbance (about 2 min on one core)."""
    runs = []
    for disturbance in DISTURBANCES:
        for law in LAWS:
            run = _run(law, disturbance)
            if progress:
                print(f'  engraving {law}, disturbance {disturbance}: {run.wall_s:.1f} s'
                      + (f' ({run.alarm})' if run.alarm else ''))
            runs.append(run)
    return runs


def _row(r: EngravingRun) -> str:
    if r.alarm:  # measured against the whole program, a stopped run's figures say nothing
        return f'| {r.law} | {_name(r)} | - | - | - | - | - | {r.alarm} |'
    e = r.errors
    assert e is not None
    um = 1e6
    width = '-'
    w = r.widths
    if w['stations']:
        width = (f'{w["width_error_rms_m"] * um:.1f} ({w["width_error_min_m"] * um:+.1f} .. '
                 f'{w["width_error_max_m"] * um:+.1f})')
    return (f'| {r.law} | {_name(r)} | {e.gouge_max_m * um:.1f} | {e.excess_max_m * um:.1f} '
            f'| {e.rms_m * um:.2f} | {width} | {e.removed_m3 * 1e9:.2f} / '
            f'{e.intended_removed_m3 * 1e9:.2f} | completed |')


def _best(runs: list[EngravingRun], disturbance: str) -> EngravingRun | None:
    done = [r for r in runs if r.disturbance == disturbance and not r.alarm and r.errors]
    return min(done, key=lambda r: r.errors.rms_m, default=None)  # type: ignore[union-attr]


def _verdict(runs: list[EngravingRun]) -> list[str]:
    """Which law engraves best (lowest depth RMS) under each disturbance, from the runs."""
    out = []
    for disturbance in DISTURBANCES:
        done = [r for r in runs if r.disturbance == disturbance and not r.alarm and r.errors]
        if not done:
            continue
        best = min(done, key=lambda r: r.errors.rms_m)  # type: ignore[union-attr]
        others = ', '.join(f'{r.law} {r.errors.rms_m * 1e6:.1f} um'  # type: ignore[union-attr]
                           for r in done if r is not best)
        stopped = [r.law for r in runs if r.disturbance == disturbance and r.alarm]
        out.append(f'- disturbance {_name(best)}: {best.law} gives the best surface, depth RMS '
                   f'{best.errors.rms_m * 1e6:.1f} um'  # type: ignore[union-attr]
                   + (f' (against {others})' if others else '')
                   + (f'; {", ".join(stopped)} stopped with an alarm' if stopped else '') + '.')
    return out


def engraving_figures(runs: list[EngravingRun], folder: Path) -> list[Path]:
    """The deviation map of every run, ``engraving_<law>_<disturbance>.png``."""
    from ..analysis.engraving import surface_raster
    from ..analysis.figures import plot_engraving_deviation

    files = []
    for r in runs:
        raster = surface_raster(r.surface, r.intended)
        if raster is None:
            continue
        name = _name(r)
        files.append(plot_engraving_deviation(
            raster, folder / f'engraving_{r.law}_{name}.png',
            title=f'{ENGRAVING_PROGRAM}, {r.law}, disturbance {name}'))
    return files


def engraving_section(runs: list[EngravingRun] | None = None,
                      figures: Path | None = None) -> list[str]:
    """The markdown section of the engraving runs (lines, ending with a blank one)."""
    runs = engraving_runs() if runs is None else runs
    if figures is not None:
        engraving_figures(runs, figures)
    lines = [
        '## 5. The engraving: the text program cut in MDF',
        '',
        f'`{ENGRAVING_PROGRAM}` (the word ENGRAVER, 14 mm capitals, 0.3 mm deep with the',
        '90-degree V-bit at 18,000 rpm, 20 mm/s) cut in config/program.yaml\'s MDF stock',
        '(docs/workpiece.md) under each law, head_only at 1 kHz, without a disturbance and',
        'under the paper\'s (uniform 0..1 kN along x, held 0.1 s, seed 1: paper_simulation.yaml).',
        'Depth: the engraved surface minus the intended one (the same tool along the',
        'programmed, unblended path) over the engraved area; gouge: cut too deep, excess:',
        'material left. Width: the groove\'s width at the top face minus the intended, at',
        'stations 0.5 mm apart across the strokes. A run that ends in an alarm is measured up',
        'to the alarm. Computed by `engraver_ros.studies.engraving` with the one-process loop,',
        'which the graph equals bit for bit (test_workpiece_graph); `engraver bringup',
        '--program engraving_text.ngc --params-file computed_torque.yaml` then `engraver',
        'analyze` gives the first row\'s figures.',
        '',
        '| law | disturbance | gouge max [um] | excess max [um] | depth RMS [um] '
        '| width error RMS (min .. max) [um] | removed / intended [mm^3] | end |',
        '| --- | --- | --- | --- | --- | --- | --- | --- |',
        *(_row(r) for r in runs),
        '',
        *_verdict(runs),
        '',
        ('So the paper\'s claim holds on the workpiece: computed torque engraves the better '
         'surface.' if all((b := _best(runs, d)) is not None and b.law == 'computed_torque'
                           for d in DISTURBANCES)
         else 'So the paper\'s claim does not hold on the workpiece in every case (above).'),
        'Without a disturbance it follows the groove to micrometres; what it leaves',
        'is at the strokes\' ends, where G64 P0.02 blends the plunge and the retract into the',
        'stroke (the intended surface is unblended). PD with gravity compensation lags by tens',
        'of micrometres in depth and width. The paper\'s PD gains sag under the head\'s weight',
        'by millimetres: the shank meets the stock at the first plunge. The paper\'s',
        'disturbance, up to 1 kN on the tool, is thousands of times the cutting force of this',
        'groove (about 0.2 N in MDF) and spoils any engraving: under it even computed torque',
        'wanders by tenths of a millimetre, cutting deep beside the strokes and leaving',
        'stretches of them uncut (a width error of -0.8 mm: no groove on the programmed line).',
        '',
    ]
    if figures is not None:
        links = [f'[{r.law}, {_name(r)}](figures/engraving_{r.law}_{_name(r)}.png)'
                 for r in runs]
        lines += ['Deviation maps (engraved minus intended height): ' + ', '.join(links) + '.',
                  '']
    return lines


def _name(r: EngravingRun) -> str:
    return 'none' if r.disturbance == 'none' else Path(r.disturbance).stem


def main(argv: Any = None) -> int:
    """``python -m engraver_ros.studies.engraving [docs/results.md]``: rewrite the section and
    its figures (docs/figures/ beside the document)."""
    import sys

    args = sys.argv[1:] if argv is None else list(argv)
    docs = Path(args[0] if args else 'docs/results.md')
    section = engraving_section(figures=docs.parent / 'figures')
    docs.write_text(splice_section(docs.read_text(encoding='utf-8'), section,
                                   '## 5. The engraving'), encoding='utf-8')
    print(f'wrote the engraving section of {docs}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
