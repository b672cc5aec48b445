"""PNG figures of runs read from bags, like the paper's (matplotlib, Agg, no pyplot).

Every figure is 1000 x 600 px (10 x 6 in at 100 dpi), with labelled axes and units and a
title naming the law and the scenario. matplotlib is imported inside the functions, so
importing this module (or :mod:`engraver_ros.analysis`) stays light.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .series import RunData

__all__ = [
    'DPI',
    'FIGSIZE_IN',
    'plot_engraving_deviation',
    'plot_engraving_surface',
    'plot_error_norm_overlay',
    'plot_rod_force_overlay',
    'plot_rod_forces',
    'plot_tip_error',
    'plot_tip_path',
]

#: Figure size [in] and resolution [dots per inch]: 1000 x 600 px.
FIGSIZE_IN = (10.0, 6.0)
DPI = 100

#: Disturbance intervals are shaded only while they cover less than this share of the run
#: (a random push on the whole run would shade everything).
SHADE_MAX_SHARE = 0.5


#: Fixed margins of a plain one-axes figure (fractions of the figure): room for the title,
#: the axis labels and the tick labels at FIGSIZE_IN, without a layout engine's solve.
PLAIN_MARGINS = {'left': 0.08, 'right': 0.985, 'bottom': 0.085, 'top': 0.93}


def _figure(rows: int = 1, *, plain: bool = False) -> tuple[Any, list[Any]]:
    """A new Agg figure of FIGSIZE_IN at DPI with ``rows`` axes sharing x; ``plain``: one
    axes at PLAIN_MARGINS (else matplotlib's constrained layout places everything)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout=None if plain else 'constrained')
    if plain:
        fig.subplots_adjust(**PLAIN_MARGINS)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, list(axes)


def _save(fig: Any, path: str | Path) -> Path:
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    # zlib level 1: a third of the encoding time for files about 10 % larger
    fig.savefig(target, dpi=DPI, format='png', pil_kwargs={'compress_level': 1})
    return target


def _label(ax: Any, xlabel: str, ylabel: str, title: str) -> None:
    """Axis labels with units, the title, a light grid and the legend."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc='best')


def _shade(ax: Any, spans: Sequence[tuple[float, float]], time_s: np.ndarray) -> None:
    """Shade the disturbance intervals (label once), unless they cover most of the run."""
    duration = float(time_s[-1] - time_s[0]) if time_s.size > 1 else 0.0
    total = sum(b - a for a, b in spans)
    if not spans or duration <= 0 or total >= SHADE_MAX_SHARE * duration:
        return
    for i, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color='tab:red', alpha=0.15, lw=0,
                   label='disturbance' if i == 0 else None)


def _against_time(run: RunData, values: np.ndarray, labels: Sequence[str], ylabel: str,
                  heading: str, path: str | Path, title: str,
                  spans: Sequence[tuple[float, float]], *, zero_line: bool = False) -> Path:
    """One line per column of ``values`` against the run's time, the disturbance shaded."""
    fig, (ax,) = _figure(plain=True)
    for column, label in zip(values.T, labels, strict=True):
        ax.plot(run.time_s, column, lw=1.0, label=label)
    _shade(ax, spans, run.time_s)
    if zero_line:
        ax.axhline(0.0, color='0.5', lw=0.5)
    _label(ax, 'time [s]', ylabel, f'{heading}: {title}' if title else heading)
    return _save(fig, path)


def plot_tip_error(run: RunData, path: str | Path, *, title: str = '',
                   spans: Sequence[tuple[float, float]] = ()) -> Path:
    """Tool tip error (reference minus tip) along x, y, z against time [mm], into the PNG
    ``path``; ``title``: the law and scenario; ``spans``: disturbance intervals [s]."""
    return _against_time(run, run.tip_error * 1e3, ('e_x', 'e_y', 'e_z'), 'tip error [mm]',
                         'Tool tip error x, y, z', path, title, spans, zero_line=True)


def plot_rod_forces(run: RunData, path: str | Path, *, title: str = '',
                    spans: Sequence[tuple[float, float]] = ()) -> Path:
    """Commanded rod forces F1..F3 against time [N], into the PNG ``path``; ``title``: the
    law and scenario; ``spans``: disturbance intervals [s]."""
    labels = [f'F{i + 1}' for i in range(run.rod_forces.shape[1])]
    return _against_time(run, run.rod_forces, labels, 'rod force, commanded [N]',
                         'Rod driving forces', path, title, spans)


def plot_tip_path(run: RunData, path: str | Path, *, title: str = '') -> Path:
    """Tool tip path and its reference in plan view (x-y [mm], equal aspect).

    Args:
        run: The run.
        path: PNG file to write.
        title: Law and scenario, appended to the figure's title.

    Returns:
        ``path``.
    """
    fig, (ax,) = _figure(plain=True)
    ref, tip = run.tip_reference * 1e3, run.tip * 1e3
    ax.plot(ref[:, 0], ref[:, 1], '--', color='0.3', lw=1.2, label='reference')
    ax.plot(tip[:, 0], tip[:, 1], color='tab:blue', lw=1.0, label='tool tip')
    ax.plot(tip[:1, 0], tip[:1, 1], 'o', color='tab:blue', ms=5, label='start')
    ax.set_aspect('equal', adjustable='datalim')
    _label(ax, 'x [mm]', 'y [mm]',
           f'Tool tip path, plan view: {title}' if title else 'Tool tip path, plan view')
    return _save(fig, path)


def plot_contour_error(run: RunData, contour: Any, path: str | Path, *,
                       title: str = '') -> Path:
    """A program run's contour error: the programmed path (thin) and the true tip's path
    coloured by its distance from it, in plan view (x-y [mm] of base_link), over that
    distance against time [mm].

    Args:
        run: The run.
        contour: Its :class:`~engraver_ros.analysis.contour.ContourError`.
        path: PNG file to write.
        title: Law and scenario, appended to the figure's title.
    """
    from matplotlib.collections import LineCollection

    fig, (top, bottom) = _figure(rows=2)
    fig.get_layout_engine().set(hspace=0.08)
    bottom.remove()
    top.remove()
    grid = fig.add_gridspec(3, 1)
    ax = fig.add_subplot(grid[:2, 0])
    ax_t = fig.add_subplot(grid[2, 0])
    for prim in contour.programmed:
        s = np.linspace(0.0, prim.length, max(2, int(prim.length / 5e-4) + 1))
        p = prim.eval_many(s)[0] * 1e3
        ax.plot(p[:, 0], p[:, 1], color='0.6', lw=0.8,
                label='programmed path' if prim is contour.programmed[0] else None)
    tip = run.tip * 1e3
    err = contour.distance_m * 1e3
    segs = list(np.stack([tip[:-1, :2], tip[1:, :2]], axis=1))
    lc = LineCollection(segs, array=err[1:], cmap='viridis', lw=1.6)
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, label='contour error [mm]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.autoscale_view()
    _label(ax, 'x [mm]', 'y [mm]', f'Contour error: {title}' if title else 'Contour error')
    ax_t.plot(contour.time_s, err, color='tab:red', lw=1.0)
    _label(ax_t, 't [s]', 'error [mm]', '')
    return _save(fig, path)


def plot_error_norm_overlay(runs: Sequence[RunData], labels: Sequence[str],
                            path: str | Path, *, title: str = '') -> Path:
    """Tool tip error norm of several runs against time [mm], one line per run.

    Args:
        runs: The runs.
        labels: Legend label of each run.
        path: PNG file to write.
        title: Figure title (default names the comparison).

    Raises:
        ValueError: ``labels`` and ``runs`` differ in length.
    """
    if len(labels) != len(runs):
        raise ValueError(f'labels must have one entry per run ({len(runs)}), got {len(labels)}')
    fig, (ax,) = _figure()
    for run, label in zip(runs, labels, strict=True):
        ax.plot(run.time_s, np.linalg.norm(run.tip_error, axis=1) * 1e3, lw=1.0, label=label)
    _label(ax, 'time [s]', 'tip error norm [mm]',
           title or f'Tool tip error norm, {len(runs)} run(s)')
    return _save(fig, path)


def plot_rod_force_overlay(runs: Sequence[RunData], labels: Sequence[str],
                           path: str | Path, *, title: str = '') -> Path:
    """Commanded rod forces of several runs against time [N], one subplot per rod.

    Args:
        runs: The runs (each with the same number of rods).
        labels: Legend label of each run.
        path: PNG file to write.
        title: Figure title (default names the comparison).

    Raises:
        ValueError: ``labels`` and ``runs`` differ in length, or ``runs`` is empty.
    """
    if not runs:
        raise ValueError('runs must hold at least one run')
    if len(labels) != len(runs):
        raise ValueError(f'labels must have one entry per run ({len(runs)}), got {len(labels)}')
    rods = max(run.rod_forces.shape[1] for run in runs)
    fig, axes = _figure(rods)
    for run, label in zip(runs, labels, strict=True):
        for i, ax in enumerate(axes[:run.rod_forces.shape[1]]):
            ax.plot(run.time_s, run.rod_forces[:, i], lw=1.0, label=label)
    for i, ax in enumerate(axes):
        ax.set_ylabel(f'F{i + 1} [N]')
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel('time [s]')
    axes[0].legend(loc='best')
    fig.suptitle(title or f'Rod driving forces, commanded, {len(runs)} run(s)')
    return _save(fig, path)


def plot_engraving_surface(raster: Any, path: str | Path, *, title: str = '') -> Path:
    """The engraved surface, shaded (light from the north-west), its depth below the top
    face coloured [mm], in plan view (x-y [mm], world).

    Args:
        raster: A :class:`~engraver_ros.analysis.engraving.SurfaceRaster`.
        path: PNG file to write.
        title: Law and scenario, appended to the figure's title.
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LightSource, Normalize

    depth = (raster.top_z_m - raster.actual_m.T) * 1e3  # rows y, columns x
    deepest = max(float(depth.max()), 1e-6)
    norm = Normalize(0.0, deepest)
    cmap = colormaps['copper_r']
    cell = raster.cell_m * 1e3
    shaded = LightSource(azdeg=315, altdeg=40).shade_rgb(
        cmap(norm(depth))[..., :3], -depth, vert_exag=4.0, dx=cell, dy=cell, blend_mode='soft')
    fig, (ax,) = _figure()
    x0, y0 = (v * 1e3 for v in raster.min_xy_m)
    ax.imshow(shaded, origin='lower', interpolation='nearest',
              extent=(x0, x0 + depth.shape[1] * cell, y0, y0 + depth.shape[0] * cell))
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, shrink=0.8,
                 label='depth below the top face [mm]')
    ax.set(xlabel='x [mm]', ylabel='y [mm]', aspect='equal',
           title=f'engraved surface (shaded){f" - {title}" if title else ""}')
    return _save(fig, path)


def plot_engraving_deviation(raster: Any, path: str | Path, *, title: str = '') -> Path:
    """The engraved surface minus the intended one [mm] over the engraved area, in plan
    view (x-y [mm], world): below zero a gouge (cut too deep), above it material left.

    Args:
        raster: A :class:`~engraver_ros.analysis.engraving.SurfaceRaster`.
        path: PNG file to write.
        title: Law and scenario, appended to the figure's title.
    """
    deviation = raster.deviation_m.T * 1e3
    finite = deviation[np.isfinite(deviation)]
    span = max(float(np.abs(finite).max()) if finite.size else 0.0, 1e-4)
    fig, (ax,) = _figure()
    cell = raster.cell_m * 1e3
    x0, y0 = (v * 1e3 for v in raster.min_xy_m)
    image = ax.imshow(deviation, origin='lower', interpolation='nearest', cmap='RdBu',
                      vmin=-span, vmax=span,
                      extent=(x0, x0 + deviation.shape[1] * cell, y0,
                              y0 + deviation.shape[0] * cell))
    fig.colorbar(image, ax=ax, shrink=0.8,
                 label='engraved - intended height [mm] (< 0 gouge, > 0 left)')
    ax.set(xlabel='x [mm]', ylabel='y [mm]', aspect='equal', facecolor='0.92',
           title=f'engraving deviation{f" - {title}" if title else ""}')
    return _save(fig, path)
