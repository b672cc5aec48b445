"""A sweep's report: each metric against each varied parameter, heat maps over two
parameters, the Pareto front of two metrics, and a markdown table, from the folder's
``sweep.json`` and ``results.parquet``.

Every statistic is over the rows with status ok and a finite value: error rows are counted
and left out, a metric a run has none of (NaN) is left out, and a cell with no value at all
shows as '-' (a blank heat-map cell, a gap in a line). A combination is one set of the
varied parameters' values (its seeds together). Metrics in metres (names ending ``_m``) are
shown in millimetres, and their headers and axis labels say mm. matplotlib (Agg, no pyplot)
is imported inside :func:`sweep_report`, so importing this module stays light.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .metrics import METRICS
from .results import RECORD, TABLE
from .spec import SweepError

__all__ = ['ParamAxis', 'ReportResult', 'param_axis', 'pareto_mask', 'sweep_report']

Floats = NDArray[np.float64]
Ints = NDArray[np.intp]
Bools = NDArray[np.bool_]

#: Figure size [in] and resolution [dots per inch]: 800 x 500 px.
FIGSIZE_IN = (8.0, 5.0)
DPI = 100
#: A line per value of the other parameter up to this many values (more: aggregated).
MAX_LINES = 8
#: Name suffix -> (factor to the shown unit, the shown unit); the first match counts.
UNITS = (('_n_s', 1.0, 'N/s'), ('_m', 1e3, 'mm'), ('_s', 1.0, 's'), ('_n', 1.0, 'N'),
         ('_rad', 1.0, 'rad'))
#: The longest error text listed under the table [characters].
ERROR_CHARS = 400


@dataclass(frozen=True)
class ReportResult:
    """The files a report wrote (all in ``folder``) and its Pareto front."""

    folder: Path
    markdown: Path
    """report.md"""
    figures: tuple[Path, ...]
    """One PNG per metric and varied parameter."""
    heatmaps: tuple[Path, ...]
    """One PNG per metric (none when fewer than two parameters vary)."""
    pareto: Path | None
    """The Pareto PNG (None: fewer than two metrics kept)."""
    pareto_front: tuple[dict[str, Any], ...] = ()
    """The non-dominated combinations' parameter values, by the first metric ascending."""

    @property
    def files(self) -> tuple[Path, ...]:
        """Every file written."""
        return (self.markdown, *self.figures, *self.heatmaps,
                *((self.pareto,) if self.pareto is not None else ()))


@dataclass(frozen=True)
class ParamAxis:
    """Where a varied parameter's distinct values go on a plot axis, and its label."""

    name: str
    keys: tuple[Hashable, ...]
    """The distinct values (lists as tuples), in axis order."""
    pos: tuple[float, ...]
    """Each key's position on the axis."""
    ticks: tuple[str, ...] | None
    """Tick labels at the positions (None: a numeric axis)."""
    label: str
    log: bool = False
    """Positive numbers spanning a decade or more: a log axis."""


@dataclass(frozen=True, eq=False)
class _Sweep:
    """A sweep's record and rows, arranged for the report's statistics."""

    folder: Path
    name: str
    parameters: tuple[str, ...]
    metrics: tuple[str, ...]
    rows: list[dict[str, Any]]
    ok: Bools
    values: dict[str, Floats]
    """Metric -> each row's value in its shown unit (NaN for error rows and missing)."""
    axes: dict[str, ParamAxis]
    index: dict[str, Ints]
    """Parameter -> each row's index into its axis' keys."""
    combos: list[tuple[int, ...]]
    """The distinct combinations (key indices, one per parameter), sorted."""
    groups: list[Ints]
    """Each combination's row indices."""


def _unit(metric: str) -> tuple[float, str]:
    """The factor from a metric's SI unit (its name's suffix) to the shown one, and that unit."""
    for suffix, factor, unit in UNITS:
        if metric.endswith(suffix):
            return factor, unit
    return 1.0, ''


def _header(metric: str) -> str:
    """A metric's name with its shown unit (mm for metres)."""
    unit = _unit(metric)[1]
    return f'{metric} [{unit}]' if unit else metric


def _text(value: Any) -> str:
    """A parameter value as a table cell or tick label."""
    if isinstance(value, (tuple, list)):
        return '[' + ', '.join(_text(v) for v in value) + ']'
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def _num(value: float) -> str:
    """A statistic with four significant digits."""
    return f'{value:.4g}'


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _key(value: Any) -> Hashable:
    """A parameter value as a dictionary key (a per-rod list as a tuple)."""
    return tuple(value) if isinstance(value, list) else value


def _plain(key: Hashable) -> Any:
    """A key as the table has the value (a per-rod tuple as a list)."""
    return list(key) if isinstance(key, tuple) else key


def _log(pos: Sequence[float]) -> bool:
    return len(pos) > 2 and min(pos) > 0 and max(pos) / min(pos) >= 10.0


def param_axis(name: str, values: Sequence[Any]) -> ParamAxis:
    """Place a parameter's values: numbers by value, per-rod lists of equal entries by the
    first entry, other lists by sorted order, strings (and the rest) as categories."""
    keys: list[Any] = list(dict.fromkeys(_key(v) for v in values))
    if all(_is_number(k) for k in keys):
        keys.sort(key=float)
        pos = tuple(float(k) for k in keys)
        return ParamAxis(name, tuple(keys), pos, None, name, _log(pos))
    index = tuple(float(i) for i in range(len(keys)))
    if all(isinstance(k, tuple) and k and all(_is_number(e) for e in k) for k in keys):
        keys.sort()
        firsts = [float(k[0]) for k in keys]
        if all(len(set(k)) == 1 for k in keys) and len(set(firsts)) == len(keys):
            n = len(keys[0])
            label = f'{name} (its first entry: the {n} entries are equal)'
            return ParamAxis(name, tuple(keys), tuple(firsts), None, label, _log(firsts))
        label = f'{name} (unequal lists, in sorted order)'
        return ParamAxis(name, tuple(keys), index, tuple(_text(k) for k in keys), label)
    keys.sort(key=lambda k: (type(k).__name__, str(k)))
    return ParamAxis(name, tuple(keys), index, tuple(_text(k) for k in keys),
                     f'{name} (categories)')


def _ticks(axis: ParamAxis) -> list[str]:
    """Tick labels of every key: the categories' texts, else the positions."""
    return list(axis.ticks) if axis.ticks is not None else [f'{p:.4g}' for p in axis.pos]


def _read_record(folder: Path) -> dict[str, Any]:
    """The sweep's record (sweep.json), with the lists the report needs."""
    if not folder.is_dir():
        raise SweepError(f'{folder}: no such sweep folder')
    path = folder / RECORD
    try:
        record = json.loads(path.read_text())
    except OSError as err:
        raise SweepError(f'{path}: cannot read the sweep record ({err.strerror or err})') \
            from err
    except ValueError as err:
        raise SweepError(f'{path}: not a JSON sweep record ({err})') from err
    if not isinstance(record, dict) or not all(
            isinstance(record.get(k), list) for k in ('parameters', 'metrics')):
        raise SweepError(f'{path}: the sweep record lists no parameters and metrics')
    return record


def _read_rows(folder: Path, parameters: Sequence[str], metrics: Sequence[str]
               ) -> list[dict[str, Any]]:
    """The result table's rows (results.parquet), checked for the record's columns."""
    import pyarrow.parquet as pq

    path = folder / TABLE
    if not path.exists():
        raise SweepError(f'{path}: no result table (no point of the sweep has finished)')
    try:
        rows: list[dict[str, Any]] = pq.read_table(path).to_pylist()
    except Exception as err:  # pyarrow raises its own errors for a bad file
        raise SweepError(f'{path}: unreadable result table ({err})') from err
    if not rows:
        raise SweepError(f'{path}: the result table has no rows')
    need = ['status', *(f'param.{p}' for p in parameters), *(f'metric.{m}' for m in metrics)]
    lacking = [c for c in need if c not in rows[0]]
    if lacking:
        raise SweepError(f'{path}: no column {", ".join(lacking)} (which {RECORD} names)')
    return rows


def _metric_values(rows: Sequence[dict[str, Any]], metric: str, ok: Bools) -> Floats:
    """Each row's value of a metric in its shown unit, NaN for error rows and missing."""
    raw = [r[f'metric.{metric}'] for r in rows]
    values = np.array([math.nan if v is None else float(v) for v in raw]) * _unit(metric)[0]
    values[~ok] = math.nan
    return values


def _load(folder: Path) -> _Sweep:
    """Read a sweep's folder and group its rows by parameter value and by combination."""
    record = _read_record(folder)
    parameters = tuple(str(p) for p in record['parameters'])
    metrics = tuple(str(m) for m in record['metrics'])
    rows = _read_rows(folder, parameters, metrics)
    ok = np.array([r['status'] == 'ok' for r in rows], dtype=bool)
    axes = {p: param_axis(p, [r[f'param.{p}'] for r in rows]) for p in parameters}
    index: dict[str, Ints] = {}
    for p in parameters:
        where = {k: i for i, k in enumerate(axes[p].keys)}
        index[p] = np.array([where[_key(r[f'param.{p}'])] for r in rows], dtype=np.intp)
    matrix = [tuple(int(index[p][i]) for p in parameters) for i in range(len(rows))]
    combos = sorted(set(matrix))
    number = {c: i for i, c in enumerate(combos)}
    combo = np.array([number[c] for c in matrix], dtype=np.intp)
    groups = [np.flatnonzero(combo == i) for i in range(len(combos))]
    return _Sweep(folder, str(record.get('name', folder.name)), parameters, metrics, rows, ok,
                  {m: _metric_values(rows, m, ok) for m in metrics}, axes, index, combos,
                  groups)


def _stats(values: Floats) -> tuple[float, float, float]:
    """Median, min and max of the finite values (NaN for none), so failures never count."""
    finite = values[np.isfinite(values)]
    if not finite.size:
        return math.nan, math.nan, math.nan
    return float(np.median(finite)), float(finite.min()), float(finite.max())


def pareto_mask(a: Floats, b: Floats) -> Bools:
    """The points no other point dominates when both ``a`` and ``b`` are minimized (equal
    points do not dominate each other, so all of them are kept)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    order = np.lexsort((b, a))
    front = np.zeros(a.size, dtype=bool)
    best_b, i = math.inf, 0
    while i < order.size:
        j = i
        while j < order.size and a[order[j]] == a[order[i]]:
            j += 1
        low = b[order[i]]  # the group of equal a is sorted by b: its least first
        if low < best_b:
            group = order[i:j]
            front[group[b[group] == low]] = True
            best_b = low
        i = j
    return front


def _choose(sweep: _Sweep, metric: str | None, x: str | None, y: str | None,
            pareto: Sequence[str] | None
            ) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, str] | None,
                       tuple[str, str] | None]:
    """The metrics and parameters to plot, the heat map's two parameters, the Pareto pair."""
    record = sweep.folder / RECORD
    for name in (metric, *(pareto or ())):
        if name is not None and name not in sweep.metrics:
            known = '' if name in METRICS else ' (and no metric has that name)'
            raise SweepError(f'{record}: the sweep keeps no metric {name!r}{known}; it keeps '
                             f'{", ".join(sweep.metrics)}')
    for name in (x, y):
        if name is not None and name not in sweep.parameters:
            raise SweepError(f'{record}: the sweep varies no parameter {name!r}; it varies '
                             f'{", ".join(sweep.parameters) or "none (seeds only)"}')
    if x is not None and x == y:
        raise SweepError(f'the heat map needs two different parameters, got {x} twice')
    if pareto is not None and (len(pareto) != 2 or pareto[0] == pareto[1]):
        raise SweepError(f'pareto: two different metrics, got {list(pareto)}')
    hx = x or next((p for p in sweep.parameters if p != y), None)
    hy = y or next((p for p in sweep.parameters if p != hx), None)
    heat = (hx, hy) if hx is not None and hy is not None else None
    pair = pareto or (sweep.metrics[:2] if len(sweep.metrics) >= 2 else None)
    return ((metric,) if metric else sweep.metrics, (x,) if x else sweep.parameters, heat,
            (pair[0], pair[1]) if pair is not None else None)


def _figure() -> tuple[Any, Any]:
    """A new Agg figure of FIGSIZE_IN at DPI with one axes (no pyplot: nothing kept open)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _file(out: Path, *parts: str) -> Path:
    """A PNG in ``out`` named by its parts (anything but letters, digits, ., _ and - as _)."""
    return out / (re.sub(r'[^A-Za-z0-9._-]+', '_', '__'.join(parts)) + '.png')


def _place(ax: Any, axis: ParamAxis, which: str) -> None:
    """An axis' label, its tick labels when categorical, its log scale when wide."""
    getattr(ax, f'set_{which}label')(axis.label)
    if axis.ticks is not None:
        getattr(ax, f'set_{which}ticks')(axis.pos, axis.ticks,
                                         rotation=30 if len(axis.ticks) > 4 else 0)
    elif axis.log:
        getattr(ax, f'set_{which}scale')('log')


def _draw(ax: Any, pos: Floats, stats: Floats, label: str, categorical: bool, first: bool,
          shift: float) -> None:
    """One group's medians and min..max: a line and a band, or for categories (no order
    between them to draw a line along) markers and bars, shifted apart by ``shift``."""
    if categorical:
        ax.errorbar(pos + shift, stats[:, 0], yerr=np.abs(stats[:, [0]].T - stats[:, 1:].T),
                    fmt='o', capsize=4, label=label)
        return
    (line,) = ax.plot(pos, stats[:, 0], marker='o', label=label)
    ax.fill_between(pos, stats[:, 1], stats[:, 2], color=line.get_color(), alpha=0.2,
                    linewidth=0, label='min..max band' if first else None)


def _plot_metric(sweep: _Sweep, metric: str, param: str, path: Path) -> Path:
    """A metric's median against a parameter, with its min..max (one line per value of
    the other parameter when exactly two vary, else over every other parameter)."""
    axis, values, at = sweep.axes[param], sweep.values[metric], sweep.index[param]
    others = [p for p in sweep.parameters if p != param]
    split = others[0] if len(others) == 1 and \
        len(sweep.axes[others[0]].keys) <= MAX_LINES else None
    groups: list[tuple[str, Bools]] = [('median', np.ones(len(sweep.rows), dtype=bool))]
    if split is not None:
        groups = [(f'{split} = {t}: median', sweep.index[split] == i)
                  for i, t in enumerate(_ticks(sweep.axes[split]))]
    fig, ax = _figure()
    categorical = axis.ticks is not None
    for g, (label, rows) in enumerate(groups):
        stats = np.array([_stats(values[rows & (at == i)]) for i in range(len(axis.keys))])
        shift = 0.25 * (g - (len(groups) - 1) / 2) / max(len(groups) - 1, 1)
        _draw(ax, np.array(axis.pos), stats, label, categorical, g == 0, shift)
    over = 'seeds' if split is not None or not others else \
        "seeds and the other parameters' values"
    shape = ('marker', 'bar') if categorical else ('line', 'band')
    ax.set_title(f'{metric}: median ({shape[0]}), min..max over {over} ({shape[1]})\n'
                 f'{_describe(metric)}; error rows left out', fontsize=10)
    _place(ax, axis, 'x')
    ax.set_ylabel(_header(metric))
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    fig.savefig(path, dpi=DPI, format='png')
    return path


def _describe(metric: str) -> str:
    """A metric's text (METRICS), for a title."""
    known = METRICS.get(metric)
    return known.text if known is not None else metric


def _cell_texts(ax: Any, grid: Floats) -> None:
    """Each heat-map cell's value, written in it (dark text on light cells, and back)."""
    finite = grid[np.isfinite(grid)]
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    size = max(5.0, min(10.0, 90.0 / max(grid.shape)))
    for (i, j), value in np.ndenumerate(grid):
        share = (value - low) / (high - low) if high > low else 0.5
        color = 'white' if math.isfinite(value) and share < 0.5 else 'black'
        ax.text(j, i, _num(value) if math.isfinite(value) else '-', ha='center',
                va='center', color=color, fontsize=size)


def _plot_heatmap(sweep: _Sweep, metric: str, x: str, y: str, path: Path) -> Path:
    """A metric's median over seeds in each cell of two parameters' values, written in."""
    ax_x, ax_y, values = sweep.axes[x], sweep.axes[y], sweep.values[metric]
    at_x, at_y = sweep.index[x], sweep.index[y]
    grid = np.array([[_stats(values[(at_x == j) & (at_y == i)])[0]
                      for j in range(len(ax_x.keys))] for i in range(len(ax_y.keys))])
    fig, ax = _figure()
    if np.isfinite(grid).any():
        image = ax.imshow(np.ma.masked_invalid(grid), origin='lower', aspect='auto',
                          cmap='viridis')
        fig.colorbar(image, ax=ax, label=f'median {_header(metric)}')
    ax.set_xlim(-0.5, len(ax_x.keys) - 0.5)
    ax.set_ylim(-0.5, len(ax_y.keys) - 0.5)
    _cell_texts(ax, grid)
    ax.set_xticks(range(len(ax_x.keys)), _ticks(ax_x),
                  rotation=30 if len(ax_x.keys) > 4 else 0)
    ax.set_yticks(range(len(ax_y.keys)), _ticks(ax_y))
    ax.set_xlabel(ax_x.label)
    ax.set_ylabel(ax_y.label)
    over = 'seeds' if len(sweep.parameters) == 2 else "seeds and the other parameters' values"
    ax.set_title(f'{metric}: median over {over} (- : no ok value)\n{_describe(metric)}',
                 fontsize=10)
    fig.savefig(path, dpi=DPI, format='png')
    return path


def _medians(sweep: _Sweep, metric: str) -> Floats:
    """Each combination's median of a metric over its seeds (NaN: no ok value)."""
    return np.array([_stats(sweep.values[metric][g])[0] for g in sweep.groups])


def _front(sweep: _Sweep, a: str, b: str) -> tuple[Floats, Floats, Bools, Ints]:
    """Combination medians of a and b, which have both, and the front's combinations by a."""
    ma, mb = _medians(sweep, a), _medians(sweep, b)
    valid = np.isfinite(ma) & np.isfinite(mb)
    front = np.zeros(ma.size, dtype=bool)
    front[valid] = pareto_mask(ma[valid], mb[valid])
    ids = np.flatnonzero(front)
    return ma, mb, valid, ids[np.lexsort((mb[ids], ma[ids]))]


def _plot_pareto(sweep: _Sweep, a: str, b: str, path: Path) -> tuple[Path, Ints]:
    """Every combination's medians of two metrics, the non-dominated ones joined (both
    minimized) and numbered as in report.md."""
    ma, mb, valid, ids = _front(sweep, a, b)
    fig, ax = _figure()
    rest = valid.copy()
    rest[ids] = False
    ax.scatter(ma[rest], mb[rest], color='0.6', s=18,
               label=f'dominated combinations ({int(rest.sum())})')
    ax.plot(ma[ids], mb[ids], '-o', color='C3', label=f'non-dominated ({ids.size})')
    for i in ids:
        ax.annotate(f'#{i + 1}', (ma[i], mb[i]), textcoords='offset points', xytext=(4, 4),
                    fontsize=8)
    ax.set_xlabel(f'median {_header(a)}')
    ax.set_ylabel(f'median {_header(b)}')
    ax.set_title(f'Pareto front of {a} and {b} (both minimized)\neach combination\'s '
                 'median over its ok seeds; # as in report.md', fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    fig.savefig(path, dpi=DPI, format='png')
    return path, ids


def _cell(values: Floats) -> str:
    """A table cell: median (min..max), or - when no ok row has a value."""
    median, low, high = _stats(values)
    if math.isnan(median):
        return '-'
    return f'{_num(median)} ({_num(low)}..{_num(high)})'


def _row(cells: Sequence[str]) -> str:
    return '| ' + ' | '.join(c.replace('|', '\\|') for c in cells) + ' |'


def _table(sweep: _Sweep, metrics: Sequence[str]) -> list[str]:
    """The markdown table: a row per combination, a metric's median and min..max over seeds."""
    header = ['#', *sweep.parameters,
              *(f'{_header(m)}: median (min..max)' for m in metrics), 'ok', 'error']
    lines = [_row(header), '|' + '---|' * len(header)]
    for c, (combo, rows) in enumerate(zip(sweep.combos, sweep.groups, strict=True)):
        params = [_text(sweep.axes[p].keys[k]) for p, k in zip(sweep.parameters, combo,
                                                                 strict=True)]
        ok = int(sweep.ok[rows].sum())
        lines.append(_row([str(c + 1), *params, *(_cell(sweep.values[m][rows]) for m in metrics),
                           str(ok), str(rows.size - ok)]))
    return lines


def _errors(sweep: _Sweep) -> list[str]:
    """Each combination with error rows: how many, and its first error (by point)."""
    lines = []
    for c, rows in enumerate(sweep.groups):
        bad = sorted((int(sweep.rows[i].get('point') or 0), int(i)) for i in rows
                     if not sweep.ok[i])
        if not bad:
            continue
        row = sweep.rows[bad[0][1]]
        text = ' '.join(str(row.get('error') or '(no error text)').split())
        if len(text) > ERROR_CHARS:
            text = text[:ERROR_CHARS] + '...'
        lines.append(f'- #{c + 1}: {len(bad)} error row(s); the first, point {bad[0][0]} '
                     f'(seed {row.get("seed")}): {text}')
    return ['## Errors', '', *lines] if lines else []


def _front_lines(sweep: _Sweep, a: str, b: str, ids: Ints) -> list[str]:
    """The Pareto front's combinations, as numbered in the table, by a ascending."""
    ma, mb = _medians(sweep, a), _medians(sweep, b)
    return [f'## Pareto front of {a} and {b} (both minimized, medians over seeds)', '',
            *(f'- #{i + 1}: {_header(a)} {_num(ma[i])}, {_header(b)} {_num(mb[i])}'
              for i in ids)]


def _markdown(sweep: _Sweep, metrics: Sequence[str], front: list[str]) -> str:
    """report.md: what the sweep is, the table, the errors and the Pareto front."""
    errors = int((~sweep.ok).sum())
    lines = [f'# Sweep {sweep.name}', '',
             f'{len(sweep.rows)} rows ({len(sweep.rows) - errors} ok, {errors} error) in '
             f'{len(sweep.combos)} combinations of '
             f'{", ".join(sweep.parameters) or "no parameter (seeds only)"}.',
             'Medians, minima and maxima are over each combination\'s seeds, from its ok rows '
             'with a value (error rows are counted, not used); - : no ok row has a value. '
             'Metrics in metres are shown in mm.', '',
             *_table(sweep, metrics), '']
    for part in (_errors(sweep), front):
        lines += [*part, ''] if part else []
    return '\n'.join(lines)


def sweep_report(folder: str | Path, *, metric: str | None = None, x: str | None = None,
                 y: str | None = None, pareto: Sequence[str] | None = None,
                 out: str | Path | None = None) -> ReportResult:
    """Write a sweep's figures, heat maps, Pareto front and report.md into ``out``.

    Args:
        folder: The sweep's folder (sweep.json and results.parquet).
        metric: Only this kept metric (None: every kept metric).
        x: Only this varied parameter on the figures' x axis, and the heat map's x.
        y: The heat map's y (default: the first other varied parameter).
        pareto: Two kept metrics, both minimized (default: the first two kept).
        out: Where the files go (default ``<folder>/report``).

    Raises:
        SweepError: the folder, its record or its table is missing or unreadable, or a
            named metric or parameter is not the sweep's (the message names the file).
    """
    import matplotlib

    matplotlib.use('Agg')
    folder = Path(folder)
    sweep = _load(folder)
    metrics, params, heat, pair = _choose(sweep, metric, x, y, pareto)
    target = Path(out) if out is not None else folder / 'report'
    target.mkdir(parents=True, exist_ok=True)
    figures = tuple(_plot_metric(sweep, m, p, _file(target, m, 'vs', p))
                    for m in metrics for p in params)
    heatmaps = () if heat is None else tuple(
        _plot_heatmap(sweep, m, *heat, _file(target, m, 'heatmap', *heat)) for m in metrics)
    pareto_png, front, lines = None, np.zeros(0, dtype=np.intp), []
    if pair is not None:
        pareto_png, front = _plot_pareto(sweep, *pair, _file(target, 'pareto', *pair))
        lines = _front_lines(sweep, *pair, front)
    markdown = target / 'report.md'
    markdown.write_text(_markdown(sweep, metrics, lines))
    values = tuple({p: _plain(sweep.axes[p].keys[k]) for p, k in zip(sweep.parameters,
                                                                    sweep.combos[i], strict=True)}
                   for i in front)
    return ReportResult(target, markdown, figures, heatmaps, pareto_png, values)
