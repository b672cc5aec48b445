"""The `engraver` command: run the emulator's core loop, and benchmark it."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import __version__
from .bag import STORAGES
from .contract import MODES
from .core import (
    LAW_NAMES,
    ConfigError,
    ControlLaw,
    Disturbance,
    MachineParams,
    PlantDivergedError,
    Trajectory,
    WorkspaceError,
)
from .core.parameter_files import REPLACEABLE, RunFiles, resolve_run_files
from .launcher.options import DEFAULTS
from .paths import config_file
from .sweeps.command import add_sweep

__all__ = ['main']


def _program_files(args: argparse.Namespace) -> tuple[list[str], str | None, Path | None]:
    """The parameter files and scenario of a run, with ``--program``'s file (a temporary
    parameter file: the caller removes it)."""
    from .nc.run import program_run_files

    return program_run_files(getattr(args, 'program', None) or None, args.params_files,
                             args.scenario)


def _simulate_run(args: argparse.Namespace) -> RunFiles:
    """The run's resolved machine, controller and scenario files (``resolve_run_files``)."""
    files, scenario_file, tmp = _program_files(args)
    try:
        return resolve_run_files(files, find=config_file, machine=args.machine,
                                 scenario=scenario_file, law=args.law, command='simulate',
                                 set_by={'rate_hz': '--rate-hz', 'substeps': '--substeps'})
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)


def _print_simulate_header(args: argparse.Namespace, run: RunFiles, machine: MachineParams,
                           law: ControlLaw, trajectory: Trajectory, disturbance: Disturbance,
                           duration_s: float) -> None:
    """The run's banner: the machine, law and scenario files, the kinematics, the stock."""
    scenario, spec = run.scenario, run.scenario.workpiece_spec
    machine_file = ', '.join(str(f) for f in run.machine_files)
    print(f'engraver {__version__}: core loop (no ROS graph), lockstep at {args.rate_hz:g} Hz')
    print(f'  machine   {machine_file}')
    print(f'  law       {law.describe()}  ({", ".join(str(f) for f in run.controller_files)})')
    print(f'  scenario  {scenario.name}: {duration_s:g} s, '
          f'{trajectory.kind}, disturbance {disturbance.kind}')
    if machine.kinematics != 'head_only':
        print(f'  kinematics {machine.kinematics}: the 5-DOF machine (gantry and head)')
    if spec is not None:
        sx, sy, depth = spec.stock_size_m
        print(f'  workpiece {spec.material.name}: {sx * 1e3:g} x {sy * 1e3:g} x '
              f'{depth * 1e3:g} mm stock, {spec.cell_m * 1e3:g} mm cells')


def _print_simulate_summary(args: argparse.Namespace, result: Any, cut: Any,
                            duration_s: float, wall: float
                            ) -> tuple[dict[str, float], dict[str, float]]:
    """The run's figures: steps and wall time, tip error, forces, tool axis, workpiece;
    returns the summaries after ``--settle-s`` and of the whole run."""
    summary = result.summary(settle_s=args.settle_s)
    summary_all = result.summary()
    print(f'  ran {len(result.time_s)} steps in {wall:.2f} s wall '
          f'({duration_s / wall:.2f}x real time)')
    print(f'  tip error, whole run:      RMS {summary_all["tip_error_rms_m"] * 1e3:9.3f} mm, '
          f'max {summary_all["tip_error_max_m"] * 1e3:9.3f} mm')
    print(f'  tip error after {args.settle_s:g} s:     RMS {summary["tip_error_rms_m"] * 1e3:9.3f}'
          f' mm, max {summary["tip_error_max_m"] * 1e3:9.3f} mm')
    print(f'  rod force range:           {summary_all["rod_force_min_n"]:9.1f} N .. '
          f'{summary_all["rod_force_max_n"]:9.1f} N')
    if 'gantry_force_min_n' in summary_all:
        print(f'  gantry force range:        {summary_all["gantry_force_min_n"]:9.1f} N .. '
              f'{summary_all["gantry_force_max_n"]:9.1f} N')
        if summary_all['tool_axis_error_max_rad'] == summary_all['tool_axis_error_max_rad']:
            print(f'  tool axis error after {args.settle_s:g} s: RMS '
                  f'{summary["tool_axis_error_rms_rad"] * 1e3:9.4f} mrad, max '
                  f'{summary["tool_axis_error_max_rad"] * 1e3:9.4f} mrad')
    if cut is not None:
        removed = cut.cutter.zmap.removed_volume_m3()
        print(f'  workpiece: {removed * 1e9:.4g} mm^3 removed, '
              f'{cut.cutter.zmap.touched_bytes / 1e6:.1f} MB of Z-map')
    return summary, summary_all


def _simulate(args: argparse.Namespace) -> int:
    from .core.cutter import CutAlarm
    from .simulation import run_loop

    run = _simulate_run(args)
    t0 = [0.0]

    def banner(machine: MachineParams, law: ControlLaw, trajectory: Trajectory,
               disturbance: Disturbance, duration_s: float) -> None:
        _print_simulate_header(args, run, machine, law, trajectory, disturbance, duration_s)
        t0[0] = time.perf_counter()

    try:
        loop = run_loop(run, law=args.law, rate_hz=args.rate_hz, substeps=args.substeps,
                        seed=args.seed, kinematics=args.kinematics, before=banner)
    except CutAlarm as err:
        print(f'engraver: error: the run stopped: {err}', file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0[0]
    summary, summary_all = _print_simulate_summary(args, loop.result, loop.cut,
                                                   loop.duration_s, wall)
    if args.json:
        print(json.dumps({'law': loop.law, 'scenario': loop.scenario.name,
                          'whole_run': summary_all, 'after_settle': summary,
                          'settle_s': args.settle_s}, indent=2))
    return 0


def _bringup(args: argparse.Namespace) -> int:
    from .launcher import BringupError, BringupOptions, bringup

    options = BringupOptions.from_namespace(args, progress=None if args.quiet else sys.stderr)
    print(f'engraver {__version__}: node graph, {options.mode} at {options.rate_hz:g} Hz')
    try:
        result = bringup(options)
    except BringupError as err:
        print(f'engraver: error: {err}', file=sys.stderr)
        return int(getattr(err, 'exit_code', 1))  # 130/143: stopped by SIGINT/SIGTERM
    m = result.summary
    print(f'  bag       {result.bag_path}')
    print(f'  ran {result.steps} steps at {result.real_time_factor:.2f}x real time '
          f'({result.wall_s:.2f} s wall with the start-up)')
    print(f'  law       {m["law"]}, scenario {m["scenario"]}')
    print(f'  tip error, whole run:  RMS {m["tip_error_rms_m"] * 1e3:9.3f} mm, '
          f'max {m["tip_error_max_m"] * 1e3:9.3f} mm')
    settled_rms, settled_max = m['settled_tip_error_rms_m'], m['settled_tip_error_max_m']
    print(f'  tip error after {m["settle_s"]:g} s: RMS {settled_rms * 1e3:9.3f} mm, '
          f'max {settled_max * 1e3:9.3f} mm')
    print(f'  rod force range:       {m["rod_force_min_n"]:9.1f} N .. '
          f'{m["rod_force_max_n"]:9.1f} N')
    e = m.get('engraving')
    if e is not None:
        width = ('' if e['width_error_rms_m'] is None else
                 f', width error RMS {e["width_error_rms_m"] * 1e3:.4f} mm')
        print(f'  engraved ({e["material"]}): {e["removed_m3"] * 1e9:.3f} of '
              f'{e["intended_removed_m3"] * 1e9:.3f} mm^3 intended; depth error gouge '
              f'{e["gouge_max_m"] * 1e3:.4f}, excess {e["excess_max_m"] * 1e3:.4f}, RMS '
              f'{e["depth_rms_m"] * 1e3:.4f} mm{width} (engraver analyze: per line)')
    print(f'  ROS domain {result.domain_id}')
    for line in m.get('warnings', []):  # from the bag: counted faults, non-OK statuses
        print(f'  {line}', file=sys.stderr)
    if args.json:
        print(json.dumps({'bag': str(result.bag_path), 'domain_id': result.domain_id, **m},
                         indent=2, default=str))
    rejected = m['faults'].get('inverse_kinematics', {}).get('rejected_unreachable', 0)
    if rejected:
        print(f'engraver: error: {rejected} tip references were unreachable and rejected (the '
              'last reachable one was held instead); the bag is complete, but the scenario '
              'did not run as written (choose "unreachable: clamp" for inverse_kinematics to '
              'accept clamping)', file=sys.stderr)
        return 3
    return 0


def _study(args: argparse.Namespace) -> int:
    from .launcher import BringupError
    from .studies import run_study, write_results
    from .studies.gains import run_gain_sweep
    from .sweeps.spec import SweepError

    print(f'engraver {__version__}: the paper\'s study through the node graph')
    try:
        done = run_study(args.output_dir)
        print("  computed torque's gain sweep (a resumed sweep runs only the rows it lacks)")
        gains = run_gain_sweep(Path(args.output_dir).parent / 'sweep_ct_gains')
    except (BringupError, SweepError) as err:
        print(f'engraver: error: {err}', file=sys.stderr)
        return 1
    print(f'  results: {write_results(done, args.docs, gain_sweep=gains)}')
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .bench import print_benchmark, run_benchmark

    print(f'engraver {__version__} core benchmark (one process, one core)')
    print_benchmark(run_benchmark(quick=args.quick))
    if args.graph:
        from .bench import print_graph_benchmark, run_graph_benchmark

        print(f'engraver {__version__} graph benchmark (six processes, 1 kHz)')
        figures = run_graph_benchmark()
        print_graph_benchmark(figures)
        if args.json:
            from pathlib import Path

            from .bench import graph_verdicts

            Path(args.json).write_text(json.dumps(
                {'figures': figures, 'targets_met': graph_verdicts(figures)}, indent=2) + '\n',
                encoding='utf-8')
            print(f'wrote {args.json}')
    if args.sweep:
        from .bench.sweep import print_sweep_benchmark, run_sweep_benchmark

        print(f'engraver {__version__} sweep benchmark (Dask, local cluster)')
        print_sweep_benchmark(run_sweep_benchmark())
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from .analysis import analyze_bag, bench_analysis, format_metrics

    if args.bench:
        seconds = bench_analysis(args.bag, repeat=3)
        with_figures = bench_analysis(args.bag, repeat=1, figures=True)
        print(f'engraver {__version__} analysis benchmark: {args.bag}')
        print(f'  read + metrics        {seconds:8.3f} s (best of 3)')
        print(f'  read + metrics + PNGs {with_figures:8.3f} s')
        print(f'target read + metrics < 2 s (for the 7 s paper run\'s bag): '
              f'{"meets" if seconds < 2.0 else "MISSES"}')
        from .analysis.engraving import bag_surface

        t0 = time.perf_counter()
        if bag_surface(args.bag) is not None:
            rebuild = time.perf_counter() - t0
            print(f'  surface rebuilt from tip/state and nc/status {rebuild:8.3f} s')
            print(f'target surface rebuild <= 10 s: {"meets" if rebuild <= 10.0 else "MISSES"}')
        return 0
    try:
        result = analyze_bag(args.bag, settle_s=args.settle_s, band_m=args.band_m,
                             out_dir=args.out)
    except OSError as err:
        print(f'engraver: error: cannot write the analysis: {err}', file=sys.stderr)
        return 2
    print(format_metrics(result.metrics))
    print(f'\nwrote {result.out_dir}/: {", ".join(f.name for f in result.files)}')
    return 0


def _compare(args: argparse.Namespace) -> int:
    from .analysis import compare_bags

    try:
        result = compare_bags(args.bags, settle_s=args.settle_s, band_m=args.band_m,
                              out_dir=args.out)
    except OSError as err:
        print(f'engraver: error: cannot write the comparison: {err}', file=sys.stderr)
        return 2
    print(result.table)
    print(f'\nwrote {result.out_dir}/: {", ".join(f.name for f in result.files)}')
    return 0


def _workpiece(args: argparse.Namespace) -> int:
    from .analysis.engraving import bag_surface, run_engraving
    from .analysis.mesh import DEFAULT_MAX_TRIANGLES, export_stl, stl_step
    from .analysis.series import load_run

    if args.surface == 'actual':  # tip/state alone: what the plant cut
        rebuilt = bag_surface(args.bag)
    else:
        engraving = run_engraving(load_run(args.bag), per_line=False)
        rebuilt = None if engraving is None else (engraving.intended, engraving.spec)
    if rebuilt is None:
        print(f'engraver: error: {args.bag} has no workpiece (its run cut nothing: custom_data '
              'has no workpiece)', file=sys.stderr)
        return 2
    zmap, spec = rebuilt
    step = args.step or stl_step(zmap)
    cell = zmap.cell_m * 1e3
    try:
        mesh = export_stl(zmap, args.stl, step)
    except OSError as err:
        print(f'engraver: error: cannot write {args.stl}: {err}', file=sys.stderr)
        return 2
    size = ' x '.join(f'{v * 1e3:g}' for v in zmap.stock.size_m)
    pooled = ('every cell' if step == 1 else
              f'every {step} cells, the lowest of each {step} x {step} block')
    chosen = '' if args.step else (f' (chosen for at most {DEFAULT_MAX_TRIANGLES:,} triangles; '
                                   '--step 1 for every cell)')
    print(f'wrote {args.stl}: the {args.surface} surface of the {size} mm '
          f'{spec.material.name} stock, {len(mesh.faces):,} triangles, top face at '
          f'{step * cell:g} mm ({pooled}){chosen}; units m, world frame')
    return 0


def _bag_repair(args: argparse.Namespace) -> int:
    from .bag import repair_bag

    print(repair_bag(args.bag, out=args.out).describe())
    return 0


def _plan(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .nc.report import run_plan

    offset = None if args.work_offset_mm is None else [x * 1e-3 for x in args.work_offset_mm]
    png = f'{Path(args.program).stem}_plan.png' if args.png is None else args.png
    try:
        result = run_plan(args.program, machine_file=args.machine, work_offset_m=offset,
                          rate_hz=args.rate_hz, json_path=args.json or None,
                          png_path=png or None, kinematics=args.kinematics)
    except (OSError, ValueError) as err:  # ProgramError, PlanError, ConfigError: ValueError
        print(f'engraver: error: {" ".join(str(err).splitlines())}', file=sys.stderr)
        return 2
    print(result.text)
    return 0


def _analysis_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments ``analyze`` and ``compare`` share."""
    parser.add_argument('--settle-s', type=float,
                        help='start of the settled window [s] (default 3 s, or half a '
                             'shorter run)')
    parser.add_argument('--band-m', type=float, default=1e-3,
                        help='band of the convergence and recovery times [m] (default 1 mm)')


def _run_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments ``simulate`` and ``bringup`` share."""
    parser.add_argument('--machine', help='machine parameter file (default machine.yaml, '
                        'unless a --params-file holds machine.* keys)')
    parser.add_argument('--params-file', action='append', default=[], dest='params_files',
                        metavar='PARAMS_FILE',
                        help='parameter file(s), e.g. pd.yaml (repeatable, later files win); '
                             'a file holding machine.*, controller.* or scenario.* keys is '
                             'read as the machine, controller or scenario file')
    parser.add_argument('--law', choices=LAW_NAMES, help="override the files' controller.law")
    parser.add_argument('--scenario', help='scenario file (default paper_simulation.yaml, '
                        'unless a --params-file holds scenario.* keys)')
    parser.add_argument('--rate-hz', type=float, default=DEFAULTS.rate_hz, help='loop rate [Hz]')
    parser.add_argument('--kinematics', choices=('head_only', 'tcp'),
                        help="override the machine file's machine.kinematics: head_only (the "
                             'paper: gantry clamped at home) or tcp (5-axis: the gantry takes '
                             'X and Y, the head Z and the tilts)')
    parser.add_argument('--program', metavar='PROGRAM.ngc',
                        help='run this part program (a path, or a name in config/programs) '
                             'instead of the scenario\'s trajectory; the scenario file '
                             'defaults to program.yaml, and the run ends with the program')


def _add_simulate(sub: Any) -> None:
    """The ``simulate`` subcommand."""
    sim = sub.add_parser('simulate', help='run the core loop of a scenario (no ROS graph)')
    _run_arguments(sim)
    sim.add_argument('--substeps', type=int, default=1, help='RK4 substeps per period')
    sim.add_argument('--seed', type=int, help="override the random disturbance's seed")
    sim.add_argument('--settle-s', type=float, default=3.0,
                     help='time after which the settled error is measured [s]')
    sim.add_argument('--json', action='store_true', help='also print the summary as JSON')
    sim.set_defaults(func=_simulate)


def _add_bringup(sub: Any) -> None:
    """The ``bringup`` subcommand."""
    up = sub.add_parser('bringup', help='run a scenario through the six nodes, record a bag')
    _run_arguments(up)
    up.add_argument('--mode', choices=MODES, default=DEFAULTS.mode)
    up.add_argument('--composed', action='store_true',
                    help='the six nodes (those not replaced) in one process on one executor '
                         '(ROS 2 composition): the same topics and bag, less CPU per step')
    up.add_argument('--replace', action='append', metavar='NODE',
                    choices=REPLACEABLE,
                    help="do not start NODE (repeatable): the graph waits for your own node "
                         'on the same topics and domain (start it with ros2 run; the domain '
                         'is printed)')
    up.add_argument('--rt-priority', type=int, default=DEFAULTS.rt_priority, metavar='N',
                    help='realtime: SCHED_FIFO priority 1-99 of the plant and the controller '
                         'where permitted (default 0: normal scheduling)')
    up.add_argument('--seed', type=int, help="override the random disturbance's seed")
    up.add_argument('--output-dir', default=DEFAULTS.output_dir, help='folder of the bags')
    up.add_argument('--storage', choices=tuple(STORAGES), default=DEFAULTS.storage)
    up.add_argument('--name', help='bag folder name (default <UTC time>_<law>_<scenario>)')
    up.add_argument('--timeout-s', type=float, help='wall-time bound of the run [s]')
    up.add_argument('--view', action='store_true',
                    help='also start the Foxglove bridge: the run live in the Foxglove app '
                         '(WebSocket, parameters, pushes; docs/visualization.md)')
    up.add_argument('--view-host', default=DEFAULTS.view_host, metavar='ADDRESS',
                    help='address the bridge listens on (default 127.0.0.1, this machine '
                         'only; another is warned of: there is no authentication)')
    up.add_argument('--view-port', type=int, default=DEFAULTS.view_port, metavar='PORT',
                    help='the bridge\'s TCP port (default 8765)')
    up.add_argument('--view-wait', action='store_true',
                    help='with --view: start the run only once a Foxglove client reads a '
                         'topic (the app sees it from its first step)')
    up.add_argument('--quiet', action='store_true', help='no progress bar')
    up.add_argument('--json', action='store_true', help='also print the metrics as JSON')
    up.set_defaults(func=_bringup)


def _add_study(sub: Any) -> None:
    """The ``study`` subcommand."""
    study = sub.add_parser('study', help="reproduce the paper's study (about 6 min)")
    study.add_argument('which', choices=('paper',), help='the study to run')
    study.add_argument('--output-dir', default='bags/study', help='folder of the bags')
    study.add_argument('--docs', default='docs/results.md', help='results document')
    study.set_defaults(func=_study)


def _add_bench(sub: Any) -> None:
    """The ``bench`` subcommand."""
    bench = sub.add_parser('bench', help='benchmark the numerical core')
    bench.add_argument('--quick', action='store_true', help='fewer repetitions')
    bench.add_argument('--graph', action='store_true',
                       help='also run the node graph: lockstep and realtime, head_only and '
                            'tcp (about 3 min)')
    bench.add_argument('--sweep', action='store_true',
                       help='also time sweeps on Dask: points per second on one and two '
                            'workers, the overhead per run (about 2 min)')
    bench.add_argument('--json', metavar='FILE',
                       help='with --graph: also write the graph figures and the targets met '
                            'as JSON (the printed names)')
    bench.set_defaults(func=_bench)


def _add_analyze(sub: Any) -> None:
    """The ``analyze`` subcommand."""
    ana = sub.add_parser(
        'analyze', help="a bag's metrics and figures",
        description='Read a bag (never the live graph), print its metrics, and write '
                    'metrics.json and the PNG figures tip_error.png, rod_forces.png and '
                    'tip_path.png into <bag>.analysis/ beside the bag folder (or --out).')
    ana.add_argument('bag', help='folder of the bag')
    _analysis_arguments(ana)
    ana.add_argument('--out', help='folder of the files (default <bag>.analysis beside the bag)')
    ana.add_argument('--bench', action='store_true',
                     help='only time the analysis of the bag (writes nothing)')
    ana.set_defaults(func=_analyze)


def _add_compare(sub: Any) -> None:
    """The ``compare`` subcommand."""
    cmp = sub.add_parser(
        'compare', help='one table and overlay figures of several bags',
        description='Analyze the bags and write compare.md, compare.csv (a row per bag), '
                    'compare_error_norm.png and compare_rod_forces.png into --out (default '
                    'the common parent folder of the bags).')
    cmp.add_argument('bags', nargs='+', metavar='BAG', help='folders of the bags')
    _analysis_arguments(cmp)
    cmp.add_argument('--out', help='folder of the files (default the common parent of the bags)')
    cmp.set_defaults(func=_compare)


def _add_bag(sub: Any) -> None:
    """The ``bag`` subcommand."""
    bag = sub.add_parser('bag', help='bag tools (repair)')
    bag_sub = bag.add_subparsers(dest='bag_command', required=True)
    rep = bag_sub.add_parser(
        'repair', help='rebuild a bag its recorder did not finish (killed, crashed)',
        description='Read every complete record of the bag\'s mcap file (up to its last '
                    'complete chunk or message) or sqlite3 database (its last committed '
                    'transaction), and write a complete bag: the same connections, bytes '
                    'and timestamps, the custom_data of its (provisional) metadata.yaml, '
                    'a new summary and metadata.yaml, as `ros2 bag reindex` does. In '
                    'place by default: the original storage file is kept as <file>.orig '
                    'and metadata.yaml as metadata.yaml.orig, never overwritten. With '
                    '--out DIR the repaired bag goes to DIR and the original is left '
                    'untouched. Prints the messages recovered per topic and the last '
                    'stamp; exit code 2 for a path that is not a bag.')
    rep.add_argument('bag', help='folder of the bag')
    rep.add_argument('--out', metavar='DIR',
                     help='write the repaired bag to DIR (a new folder) instead of in place')
    rep.set_defaults(func=_bag_repair)


def _add_workpiece(sub: Any) -> None:
    """The ``workpiece`` subcommand."""
    piece = sub.add_parser(
        'workpiece', help="a bag's machined workpiece as an STL mesh",
        description='Rebuild the surface the run engraved from the bag (tip/state, the '
                    'program and the workpiece it recorded) and write the machined stock as '
                    'a closed binary STL mesh [m, world]. Exit code 2 for a bag without a '
                    'workpiece.')
    piece.add_argument('bag', help='folder of the bag')
    piece.add_argument('--stl', required=True, metavar='FILE', help='the STL file to write')
    piece.add_argument('--surface', choices=('actual', 'intended'), default='actual',
                       help="the machine's engraving (default) or the program's")
    piece.add_argument('--step', type=int, metavar='N',
                       help='a vertex every N cells (default: the smallest N within 2 M '
                            'triangles)')
    piece.set_defaults(func=_workpiece)


def _add_animate(sub: Any) -> None:
    """The ``animate`` subcommand."""
    from .analysis import animate

    anim = sub.add_parser('animate', help="a GIF (or MP4) of the machine and the tip path "
                          'from a bag', description=animate.DESCRIPTION)
    animate.add_arguments(anim)
    anim.set_defaults(func=animate.run)


def _add_plan(sub: Any) -> None:
    """The ``plan`` subcommand."""
    plan = sub.add_parser(
        'plan', help="a part program's plan: peaks against the limits, deviation, figure",
        description='Read, interpret and plan an NC program for the machine (no run), print '
                    'what it asks of the machine (path and rod peaks against the limits, the '
                    'largest deviation from the programmed path and its line), and draw the '
                    'programmed and planned paths. Exit code 2 for a bad or missing program.')
    plan.add_argument('program', help='the .ngc file (or a name in config/programs)')
    plan.add_argument('--json', metavar='FILE', help='also write the report as JSON')
    plan.add_argument('--png', metavar='FILE',
                      help="the figure (default <program stem>_plan.png here; '' for none)")
    plan.add_argument('--machine', metavar='FILE', help='machine file (default machine.yaml)')
    plan.add_argument('--work-offset-mm', type=float, nargs=3, metavar=('X', 'Y', 'Z'),
                      help='G54: program zero in base_link [mm] (default 0 0 -500)')
    plan.add_argument('--rate-hz', type=float, default=1000.0, help='control rate [Hz]')
    plan.add_argument('--kinematics', choices=('head_only', 'tcp'),
                      help="plan for this kinematic mode (default: the machine file's "
                           'machine.kinematics): tcp also limits the gantry axes and takes '
                           'A and B words')
    plan.set_defaults(func=_plan)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='engraver', description=__doc__)
    parser.add_argument('--version', action='version', version=f'engraver {__version__}')
    sub = parser.add_subparsers(dest='command', required=True)
    _add_simulate(sub)
    _add_bringup(sub)
    _add_study(sub)
    _add_bench(sub)
    _add_analyze(sub)
    _add_compare(sub)
    _add_bag(sub)
    _add_workpiece(sub)
    _add_animate(sub)
    _add_plan(sub)
    add_sweep(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `engraver` console script."""
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ConfigError, FileNotFoundError, WorkspaceError, PlantDivergedError,
            ValueError) as err:
        print(f'engraver: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
