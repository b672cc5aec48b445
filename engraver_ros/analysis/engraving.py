"""The engraving measured: the surface the machine cut against the one the program meant.

The actual surface is the stock cut along the tool tip's recorded positions, step by
step, with the tool and spindle of each step's program line (:class:`.nc.spindle.
SpindleTimeline`). The intended surface is the same stock cut by the same tools along the
programmed, unblended path (:func:`.nc.distance.programmed_path`): every feed move with
the spindle turning, arcs as chords whose sagitta is at most a quarter cell. Both are
Z-maps of the same cells, compared cell by cell over the engraved area (the cells either
surface cut); a program line's area is the cells its own steps or its own programmed
cut reached. The groove's width is measured across the programmed strokes at stations
along them (:func:`groove_widths`).
"""

from __future__ import annotations

import itertools
import json
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..contract import NS_PER_S, stamp_ns
from ..core.machine_kinematics import axis_of_quaternion, cut_axis
from ..core.tool import Tool
from ..core.workpiece import Stock, Vec, WorkpieceSpec, ZMap, pool_cells
from ..nc.distance import programmed_path
from ..nc.geometry import Arc
from ..nc.moves import ArcFeed, Program, StraightFeed
from ..nc.spindle import SpindleTimeline
from .program import bag_program, read_status, sample_lines
from .series import RunData

__all__ = [
    'Engraving',
    'EngravingErrors',
    'IntendedCut',
    'SurfaceRaster',
    'WidthStation',
    'bag_surface',
    'bilinear_heights',
    'compare_surfaces',
    'cut_along',
    'engraving_metrics',
    'groove_widths',
    'intended_cuts',
    'intended_surface',
    'run_engraving',
    'surface_raster',
    'width_stats',
]

#: The spacing of the width stations along a stroke [m].
WIDTH_STATION_M = 0.5e-3


@dataclass(frozen=True)
class EngravingErrors:
    """The actual surface against the intended one, over the engraved area [m, m^2, m^3]."""

    engraved_area_m2: float
    """The area either surface cut."""
    gouge_max_m: float
    """The most material removed beyond the intended surface (>= 0)."""
    excess_max_m: float
    """The most material left above the intended surface (>= 0)."""
    rms_m: float
    """The RMS of the actual minus the intended height over the engraved area."""
    removed_m3: float
    """The volume the machine removed."""
    intended_removed_m3: float
    """The volume the program meant to remove."""


@dataclass(frozen=True)
class IntendedCut:
    """One straight piece of the programmed cut: its program line, its tool, and its
    tip's start and end [m, world]."""

    line: int
    tool: Tool
    start: Vec
    end: Vec
    axes: tuple[Vec, Vec] | None = None
    """The tool's axis at the start and end (unit, up the shank; None: vertical)."""


@dataclass(frozen=True)
class WidthStation:
    """The groove's width at the top face across a programmed stroke at (x, y) [m]."""

    x_m: float
    y_m: float
    line: int
    intended_m: float
    actual_m: float
    """0 where the machine missed the groove's centre line."""


def _maps_like(zmap: ZMap) -> defaultdict[int, ZMap]:
    """Per program line, a map of ``zmap``'s stock and cells, made on first use."""
    return defaultdict(lambda: ZMap(zmap.stock, zmap.cell_m, zmap.tile))


def cut_along(zmap: ZMap, tools: Mapping[int, Tool], timeline: SpindleTimeline,
              tips: Sequence[Vec], lines: Sequence[int] | np.ndarray,
              per_line: dict[int, ZMap] | None = None,
              axes: Sequence[Vec] | None = None) -> None:
    """Cut ``zmap`` along consecutive tip positions [m, world], each step from tip k-1 to
    tip k with the tool in the spindle while line ``lines[k]`` runs (none: no cut), its
    axis vertical or ``axes[k - 1]`` to ``axes[k]`` (a tcp run's); with ``per_line`` (a
    defaultdict of maps), each step also cuts that line's own map."""
    for k in range(1, len(tips)):
        line = int(lines[k])
        tool = tools.get(timeline.at(line).tool)
        if tool is not None:
            turn = None if axes is None else (axes[k - 1], axes[k])
            zmap.cut(tool, tips[k - 1], tips[k], turn)
            if per_line is not None:
                per_line[line].cut(tool, tips[k - 1], tips[k], turn)


def intended_cuts(program: Program, cell_m: float, tools: Mapping[int, Tool],
                  tilted: bool = False) -> list[IntendedCut]:
    """The straight pieces of ``program``'s programmed cut: every feed move with a tool of
    the table loaded and the spindle turning; arcs as chords whose sagitta
    r (1 - cos(a / 2)) is at most ``cell_m`` / 4; with ``tilted`` (tcp), the tool along the
    programmed tilts (linear along each move, as the planner takes them)."""
    out = []
    timeline = SpindleTimeline(program)
    for prim in programmed_path(program):
        move = program.moves[prim.move]
        if not isinstance(move, (StraightFeed, ArcFeed)):
            continue
        spindle = timeline.at(move.source.line)
        tool = tools.get(spindle.tool)
        if tool is None or not spindle.turning:
            continue
        pieces = 1
        if isinstance(prim, Arc):
            chord_angle = 2.0 * math.acos(max(-1.0, 1.0 - cell_m / (4.0 * prim.radius)))
            pieces = max(1, math.ceil(abs(prim.angle) / chord_angle))
        fractions = np.linspace(0.0, 1.0, pieces + 1)
        points = [prim.point(float(f) * prim.length) for f in fractions]
        if not tilted:
            out += [IntendedCut(move.source.line, tool, a, b)
                    for a, b in itertools.pairwise(points)]
            continue
        (a0, b0), (a1, b1) = move.start_tilt_rad, move.end_tilt_rad
        axes = [cut_axis(a0 + f * (a1 - a0), b0 + f * (b1 - b0)) for f in fractions]
        out += [IntendedCut(move.source.line, tool, points[i], points[i + 1],
                            (axes[i], axes[i + 1])) for i in range(pieces)]
    return out


def intended_surface(program: Program, stock: Stock, cell_m: float,
                     tools: Mapping[int, Tool], per_line: dict[int, ZMap] | None = None,
                     cuts: Sequence[IntendedCut] | None = None) -> ZMap:
    """The stock cut along ``program``'s programmed path by the tools it loads (``cuts``:
    :func:`intended_cuts`, given when the caller has them); with ``per_line``, each
    line's own cut also goes into its map."""
    zmap = ZMap(stock, cell_m)
    for c in cuts if cuts is not None else intended_cuts(program, cell_m, tools):
        zmap.cut(c.tool, c.start, c.end, c.axes)
        if per_line is not None:
            per_line[c.line].cut(c.tool, c.start, c.end, c.axes)
    return zmap


def _same_cells(*maps: ZMap) -> None:
    first = maps[0]
    for other in maps[1:]:
        if (other.stock, other.cell_m, other.tile) != (first.stock, first.cell_m, first.tile):
            raise ValueError('the surfaces are not of the same stock and cells')


def compare_surfaces(actual: ZMap, intended: ZMap,
                     area: Sequence[ZMap] | None = None) -> EngravingErrors:
    """Cell by cell over the engraved area: the cells that the maps of ``area`` cut
    (default: the two surfaces themselves); the volumes are the two surfaces' whole.

    Raises:
        ValueError: the maps are not of the same stock and cells.
    """
    region = tuple(area) if area is not None else (actual, intended)
    _same_cells(actual, intended, *region)
    top = actual.stock.top_z_m
    blank = np.full((actual.tile, actual.tile), top)
    squares, cells, gouge, excess = 0.0, 0, 0.0, 0.0
    for key in set().union(*(m.tiles for m in region)):
        engraved = np.zeros((actual.tile, actual.tile), dtype=bool)
        for m in region:
            engraved |= m.tiles.get(key, blank) < top
        if not engraved.any():
            continue
        a, b = actual.tiles.get(key, blank), intended.tiles.get(key, blank)
        deviation = (a - b)[engraved]
        squares += float(np.sum(deviation * deviation))
        cells += int(deviation.size)
        gouge = max(gouge, float(-deviation.min()))
        excess = max(excess, float(deviation.max()))
    area_m2 = cells * actual.cell_m * actual.cell_m
    return EngravingErrors(engraved_area_m2=area_m2, gouge_max_m=max(gouge, 0.0),
                           excess_max_m=max(excess, 0.0),
                           rms_m=math.sqrt(squares / cells) if cells else 0.0,
                           removed_m3=actual.removed_volume_m3(),
                           intended_removed_m3=intended.removed_volume_m3())


# -- the groove's width --------------------------------------------------------------------

def bilinear_heights(zmap: ZMap, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The surface's height at world points (x, y) [m]: bilinear between cell centres."""
    x0, y0 = zmap.stock.min_xy_m
    fi = (np.asarray(x) - x0) / zmap.cell_m - 0.5
    fj = (np.asarray(y) - y0) / zmap.cell_m - 0.5
    i, j = np.floor(fi).astype(int), np.floor(fj).astype(int)
    i0, i1 = max(int(i.min()), 0), min(int(i.max()) + 2, zmap.shape[0])
    j0, j1 = max(int(j.min()), 0), min(int(j.max()) + 2, zmap.shape[1])
    window = zmap.heights(i0, i1, j0, j1)
    a = np.clip(i - i0, 0, window.shape[0] - 1)
    b = np.clip(j - j0, 0, window.shape[1] - 1)
    a1, b1 = np.minimum(a + 1, window.shape[0] - 1), np.minimum(b + 1, window.shape[1] - 1)
    u, v = fi - i, fj - j
    out: np.ndarray = ((1 - u) * (1 - v) * window[a, b] + u * (1 - v) * window[a1, b]
                       + (1 - u) * v * window[a, b1] + u * v * window[a1, b1])
    return out


def _edge(offsets: np.ndarray, h: np.ndarray, top: float, inner: int, outer: int,
          step: int) -> float:
    """Where the profile reaches the top between sample ``outer`` (at the top) and
    ``inner`` (the outermost below it), ``step`` = +1 or -1 inward [m along the normal]:
    the flank's line through two samples a cell and more inside, extended to the top
    (exact for a straight flank), else the middle of the two samples (a wall)."""
    k = 3  # samples are half a cell apart: three is 1.5 cells, past the bilinear blend
    a, b = inner + step * k, inner + 2 * step * k
    if 0 <= b < len(h) and h[a] < top and h[b] < h[a]:
        crossing = offsets[a] + (top - h[a]) * (offsets[a] - offsets[b]) / (h[a] - h[b])
        lo, hi = sorted((offsets[outer], offsets[a]))
        if lo <= crossing <= hi:
            return float(crossing)
    return float(0.5 * (offsets[inner] + offsets[outer]))


def _width(offsets: np.ndarray, h: np.ndarray, top: float) -> float | None:
    """The width of the cut run of samples around the centre: 0 if the centre is not cut,
    None if the run reaches the window's end (another stroke crosses here)."""
    below = h < top
    centre = len(h) // 2
    if not below[centre]:
        return 0.0
    left = centre
    while left > 0 and below[left - 1]:
        left -= 1
    right = centre
    while right < len(h) - 1 and below[right + 1]:
        right += 1
    if left == 0 or right == len(h) - 1:
        return None
    return (_edge(offsets, h, top, right, right + 1, -1)
            - _edge(offsets, h, top, left, left - 1, +1))


def groove_widths(actual: ZMap, intended: ZMap, cuts: Sequence[IntendedCut],
                  spacing_m: float = WIDTH_STATION_M) -> tuple[list[WidthStation], int]:
    """The groove's width at the top face, intended and actual, at stations ``spacing_m``
    apart along each level programmed stroke below the top, clear of its ends by the
    groove's half width and two cells; and the count of stations skipped because the
    intended or actual groove there does not come back to the top within the window
    (strokes that cross or touch)."""
    _same_cells(actual, intended)
    top, cell = actual.stock.top_z_m, actual.cell_m
    stations, skipped = [], 0
    for c in cuts:
        depth = top - c.start[2]
        dx, dy = c.end[0] - c.start[0], c.end[1] - c.start[1]
        length = math.hypot(dx, dy)
        if not depth > 0.0 or c.end[2] != c.start[2] or length == 0.0:
            continue
        half = c.tool.radius_at(depth)
        clear = half + 2.0 * cell
        if length <= 2.0 * clear:
            continue
        ux, uy = dx / length, dy / length
        reach = 1.5 * half + 6.0 * cell
        offsets = np.arange(-reach, reach + 0.25 * cell, 0.5 * cell)
        offsets -= offsets[len(offsets) // 2]  # the middle sample on the stroke
        for s in np.arange(clear, length - clear + 1e-12, spacing_m):
            px, py = c.start[0] + s * ux, c.start[1] + s * uy
            x, y = px - offsets * uy, py + offsets * ux
            wide = _width(offsets, bilinear_heights(intended, x, y), top)
            got = _width(offsets, bilinear_heights(actual, x, y), top)
            if wide is None or got is None or wide == 0.0:
                skipped += 1
                continue
            stations.append(WidthStation(float(px), float(py), c.line, wide, got))
    return stations, skipped


# -- a run's engraving ---------------------------------------------------------------------

@dataclass
class Engraving:
    """A run's engraving: both surfaces, per program line their own cuts, the width
    stations, and the cutting force of each sample [N, world]."""

    spec: WorkpieceSpec
    actual: ZMap
    intended: ZMap
    actual_lines: dict[int, ZMap]
    intended_lines: dict[int, ZMap]
    widths: list[WidthStation]
    widths_skipped: int
    time_s: np.ndarray
    lines: np.ndarray
    cutting_force: np.ndarray | None
    texts: dict[int, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _spec(custom_data: Mapping[str, str], source: str) -> WorkpieceSpec | None:
    raw = custom_data.get('workpiece')
    if raw is None or raw in ('', '{}'):
        return None
    try:
        return WorkpieceSpec.from_mapping(json.loads(raw))
    except (ValueError, TypeError) as err:
        raise ValueError(f'{source}: custom_data workpiece: {err}') from err


def bag_surface(bag: str | Path) -> tuple[ZMap, WorkpieceSpec] | None:
    """The surface a run cut, rebuilt from its bag's /tip/state and nc/status alone (and its
    custom_data: the program, the machine, the workpiece), as the plant cut it; None
    without a workpiece.

    Raises:
        BagError: the bag cannot be read or lacks /tip/state; ValueError: a workpiece
            without a program, or a workpiece entry the code does not take (named).
    """
    from ..bag import read_metadata

    path = Path(bag)
    custom = {str(k): str(v) for k, v in (read_metadata(path).get('custom_data') or {}).items()}
    spec = _spec(custom, str(path))
    if spec is None:
        return None
    ran = bag_program(custom, str(path))
    if ran is None:
        raise ValueError(f'{path}: the bag has a workpiece but no program')
    time_s, tips, axes = _recorded_tool(path, ran.machine.kinematics == 'tcp')
    zmap = ZMap(spec.stock(ran.program.work_offset_m), spec.cell_m)
    cut_along(zmap, ran.machine.tool_table, SpindleTimeline(ran.program), tips,
              sample_lines(read_status(path), time_s), axes=axes)
    return zmap, spec


def _recorded_tool(bag: Path, tcp: bool) -> tuple[np.ndarray, list[Vec], list[Vec] | None]:
    """Every /tip/state of the bag in stamp order: times [s], tips [m] and, in tcp, the
    axes of their orientations (as the plant cut: :func:`.core.machine_kinematics.
    cut_axis`)."""
    from ..bag import read_messages

    states = {stamp_ns(m.header.stamp): m.pose for _, m in read_messages(bag, '/tip/state')}
    stamps = sorted(states)
    tips = [(float(states[k].position.x), float(states[k].position.y),
             float(states[k].position.z)) for k in stamps]
    axes = None
    if tcp:
        axes = [axis_of_quaternion(float(states[k].orientation.x),
                                   float(states[k].orientation.y),
                                   float(states[k].orientation.z),
                                   float(states[k].orientation.w)) for k in stamps]
    return np.array(stamps, dtype=float) / NS_PER_S, tips, axes


def run_engraving(run: RunData, per_line: bool = True) -> Engraving | None:
    """The engraving of a run, rebuilt from the bag alone (or from the one-process loop's
    samples, :func:`engraver_ros.simulation.run_data`), or None when it had no workpiece
    (custom_data ``workpiece``, the plant's report; see :mod:`.program` for the program);
    with ``per_line``, also each program line's own cuts (none otherwise).

    The actual surface is cut along /tip/state's samples as the plant cut it (equal bit
    for bit when no sample is missing; a missing one is cut across, and said in
    ``notes``).

    Raises:
        ValueError: a workpiece without a program, or a workpiece entry the code does not
            take (named).
    """
    spec = _spec(run.custom_data, str(run.path))
    if spec is None:
        return None
    ran = bag_program(run.custom_data, str(run.path))
    if ran is None:
        raise ValueError(f'{run.path}: the bag has a workpiece but no program')
    program, tools = ran.program, ran.machine.tool_table
    stock = spec.stock(program.work_offset_m)
    lines = sample_lines(run.status, run.time_s)
    actual = ZMap(stock, spec.cell_m)
    actual_lines = _maps_like(actual) if per_line else None
    tcp = ran.machine.kinematics == 'tcp'
    if run.path is not None:  # every tip state, with its orientation's axis in tcp
        tip_s, tips, axes = _recorded_tool(run.path, tcp)
        tip_lines = sample_lines(run.status, tip_s)
    else:  # the one-process loop's samples (simulation.run_data): its tilts in tcp
        tip_s, tips, tip_lines = run.time_s, [tuple(p) for p in run.tip], lines
        axes = None if not tcp or run.tilts is None else \
            [cut_axis(float(a), float(b)) for a, b in run.tilts]
    cut_along(actual, tools, SpindleTimeline(program), tips, tip_lines,
              actual_lines, axes)
    cuts = intended_cuts(program, spec.cell_m, tools, tilted=tcp)
    intended_lines = _maps_like(actual) if per_line else None
    intended = intended_surface(program, stock, spec.cell_m, tools, intended_lines, cuts)
    widths, skipped = groove_widths(actual, intended, cuts)
    notes = []
    rate = run.custom_data.get('rate_hz')
    if rate is not None and len(tip_s) > 1:
        steps = np.round(np.diff(tip_s) * float(rate)).astype(int)
        if (steps != 1).any():
            notes.append(f'{int(np.sum(steps - 1))} tip state(s) missing: the surface is cut '
                         'straight across each gap, not as the plant cut it')
    texts = {m.source.line: m.source.text for m in program.moves}
    return Engraving(spec, actual, intended, dict(actual_lines or {}),
                     dict(intended_lines or {}), widths, skipped, run.time_s, lines,
                     run.cutting_force, texts, notes)


def _errors(e: EngravingErrors) -> dict[str, float]:
    """The depth errors over the engraved area [m^2, m]."""
    return {'engraved_area_m2': e.engraved_area_m2, 'gouge_max_m': e.gouge_max_m,
            'excess_max_m': e.excess_max_m, 'depth_rms_m': e.rms_m}


def width_stats(stations: Sequence[WidthStation]) -> dict[str, Any]:
    """The width error (actual minus intended) at the stations: max, min, RMS [m], the
    count and the mean intended width [m] (None without a station)."""
    if not stations:
        return {'stations': 0, 'width_error_max_m': None, 'width_error_min_m': None,
                'width_error_rms_m': None, 'intended_width_mean_m': None}
    error = np.array([s.actual_m - s.intended_m for s in stations])
    return {'stations': len(stations), 'width_error_max_m': float(error.max()),
            'width_error_min_m': float(error.min()),
            'width_error_rms_m': float(np.sqrt(np.mean(error ** 2))),
            'intended_width_mean_m': float(np.mean([s.intended_m for s in stations]))}


def _peak_force(e: Engraving, select: np.ndarray | None = None) -> dict[str, Any]:
    if e.cutting_force is None:
        return {'peak_force_n': None, 'peak_force_time_s': None}
    norm = np.linalg.norm(e.cutting_force, axis=1)
    if select is not None:
        norm = np.where(select, norm, -1.0)
    k = int(np.argmax(norm)) if norm.size else 0
    if not norm.size or norm[k] < 0.0:
        return {'peak_force_n': None, 'peak_force_time_s': None}
    return {'peak_force_n': float(norm[k]), 'peak_force_time_s': float(e.time_s[k]),
            'peak_force_line': int(e.lines[k])}


def engraving_metrics(e: Engraving) -> dict[str, Any]:
    """``engraving``: the workpiece, overall and per program line: depth error (gouge and
    excess max, RMS over the engraved area [m]), removed volume against intended [m^3],
    the groove width error (actual minus intended at the stations [m]) and the peak
    cutting force (norm [N], its time [s] and line); per line only when ``e`` has each
    line's own cuts (:func:`run_engraving`'s ``per_line``)."""
    whole = compare_surfaces(e.actual, e.intended)
    overall = {**_errors(whole), 'removed_m3': whole.removed_m3,
               'intended_removed_m3': whole.intended_removed_m3, **width_stats(e.widths),
               **_peak_force(e)}
    per_line = {}
    for line in sorted(set(e.actual_lines) | set(e.intended_lines)):
        area = [m for m in (e.actual_lines.get(line), e.intended_lines.get(line))
                if m is not None]
        errors = compare_surfaces(e.actual, e.intended, area)
        per_line[str(line)] = {
            'text': e.texts.get(line, ''), **_errors(errors),
            'removed_m3': e.actual_lines[line].removed_volume_m3()
            if line in e.actual_lines else 0.0,
            'intended_removed_m3': e.intended_lines[line].removed_volume_m3()
            if line in e.intended_lines else 0.0,
            **width_stats([s for s in e.widths if s.line == line]),
            **_peak_force(e, e.lines == line)}
    return {'material': e.spec.material.name, 'cell_m': e.spec.cell_m,
            'stock_size_m': list(e.spec.stock_size_m), **overall,
            'widths_skipped': e.widths_skipped, 'per_line': per_line, 'notes': e.notes}


# -- rasters for the figures -----------------------------------------------------------------

@dataclass(frozen=True)
class SurfaceRaster:
    """The engraved window of both surfaces, pooled to at most ``max_cells`` a side:
    heights (the lowest of each block) [m] and the deviation actual - intended (the one of
    largest size in each block, NaN outside the engraved area) [m]; the window's lower
    corner and its pooled cell [m]."""

    actual_m: np.ndarray
    deviation_m: np.ndarray
    min_xy_m: tuple[float, float]
    cell_m: float
    top_z_m: float


def surface_raster(actual: ZMap, intended: ZMap, margin_cells: int = 20,
                   max_cells: int = 1600) -> SurfaceRaster | None:
    """The engraved window of the two surfaces (None if neither was cut)."""
    _same_cells(actual, intended)
    boxes = [box for box in (actual.tile_box(margin_cells), intended.tile_box(margin_cells))
             if box is not None]
    if not boxes:
        return None
    i0, j0 = min(b[0] for b in boxes), min(b[2] for b in boxes)
    i1, j1 = max(b[1] for b in boxes), max(b[3] for b in boxes)
    top = actual.stock.top_z_m
    done, meant = actual.heights(i0, i1, j0, j1), intended.heights(i0, i1, j0, j1)
    cut = (done < top) | (meant < top)
    if not cut.any():
        return None
    ci, cj = np.flatnonzero(cut.any(axis=1)), np.flatnonzero(cut.any(axis=0))
    lo_i, hi_i = max(ci[0] - margin_cells, 0), min(ci[-1] + 1 + margin_cells, cut.shape[0])
    lo_j, hi_j = max(cj[0] - margin_cells, 0), min(cj[-1] + 1 + margin_cells, cut.shape[1])
    done, meant = done[lo_i:hi_i, lo_j:hi_j], meant[lo_i:hi_i, lo_j:hi_j]
    deviation = np.where(cut[lo_i:hi_i, lo_j:hi_j], done - meant, np.nan)
    factor = max(1, math.ceil(max(done.shape) / max_cells))
    x0, y0 = actual.centre(i0 + lo_i, j0 + lo_j)
    cell = actual.cell_m
    return SurfaceRaster(pool_cells(done, factor, lowest=True), pool_cells(deviation, factor),
                         (float(x0) - 0.5 * cell, float(y0) - 0.5 * cell), cell * factor, top)
