"""`engraver sweep SPEC` (run or resume a sweep) and `engraver sweep report DIR`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .engine import SweepResult

__all__ = ['add_sweep']


def add_sweep(sub: Any) -> None:
    """The ``sweep`` subcommand."""
    sweep = sub.add_parser(
        'sweep', help='a sweep or Monte Carlo study of the one-process loop on Dask',
        description='engraver sweep SPEC.yaml: run (or resume) the sweep of a spec; '
                    'engraver sweep report DIR: its figures and table (docs/sweeps.md)')
    sweep.add_argument('spec', help="the sweep's spec file, or 'report'")
    sweep.add_argument('folder', nargs='?', help="report: the sweep's folder")
    sweep.add_argument('--scheduler', help='a Dask scheduler (tcp://HOST:8786); default: a '
                                           'local cluster, started and closed here')
    sweep.add_argument('--workers', type=int, help='worker processes of the local cluster '
                                                   '(default: one per core)')
    sweep.add_argument('--out', help="the sweep's folder (default bags/sweep_<name>); "
                                     "report: where the report goes (default DIR/report)")
    sweep.add_argument('--graph', type=int, default=0, metavar='K',
                       help='then run K of the points through the six-node graph and check '
                            'each equals its one-process run bit for bit')
    sweep.add_argument('--quiet', action='store_true', help='no progress bar')
    sweep.add_argument('--metric', help='report: this metric only')
    sweep.add_argument('--x', help='report: this parameter on the x axis only')
    sweep.add_argument('--y', help="report: the heat map's second parameter")
    sweep.add_argument('--pareto', nargs=2, metavar=('A', 'B'),
                       help='report: the Pareto front of these two metrics (both minimized)')
    sweep.set_defaults(func=_sweep)


def _report(args: argparse.Namespace) -> int:
    from .report import sweep_report

    if args.folder is None:
        raise ValueError('engraver sweep report DIR: the sweep folder is missing')
    result = sweep_report(Path(args.folder), metric=args.metric, x=args.x, y=args.y,
                          pareto=tuple(args.pareto) if args.pareto else None, out=args.out)
    for path in result.files:
        print(f'  {path}')
    return 0


def _graph(count: int, result: SweepResult) -> int:
    """Run ``count`` of the sweep's points through the graph; 1 if any differs or fails."""
    from ..launcher import BringupError
    from .graph import check_in_graph, spread

    chosen = [result.checked[i] for i in spread(count, len(result.checked))]
    failed = 0
    try:
        checks = check_in_graph(result.spec, chosen, result.folder / 'points',
                                result.folder / 'graph')
    except BringupError as err:
        print(f'engraver: error: a graph run of the sweep failed: {err}', file=sys.stderr)
        return 1
    for check in checks:
        verdict = 'equal bit for bit' if check.equal else 'DIFFERS'
        print(f'  graph point {check.point}: {verdict} to its one-process run ({check.bag})')
        for line in check.differences:
            print(f'    {line}')
        failed += not check.equal
    return 1 if failed else 0


def _sweep(args: argparse.Namespace) -> int:
    if args.spec == 'report':
        return _report(args)
    if args.folder is not None:
        raise ValueError(f'engraver sweep {args.spec} {args.folder}: one spec file (or: '
                         'engraver sweep report DIR)')
    from .engine import run_sweep

    try:
        result = run_sweep(args.spec, out=args.out, scheduler=args.scheduler,
                           workers=args.workers, progress=None if args.quiet else sys.stderr)
    except KeyboardInterrupt:
        print('engraver: sweep interrupted: the finished rows are kept; the same command '
              'goes on from them', file=sys.stderr)
        return 130
    print(f'  sweep     {result.folder}: {result.points} points, {result.ran} run now '
          f'on {result.workers} workers in {result.wall_s:.1f} s')
    print(f'  results   {result.folder / "results.parquet"} (and results.csv)')
    if result.errors:
        print(f'  {result.errors} points failed (status error); the first: '
              f'{result.first_error}')
    return _graph(args.graph, result) if args.graph else 0
