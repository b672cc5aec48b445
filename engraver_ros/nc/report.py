"""What a planned program asks of the machine: peaks against the limits, deviation, figure.

``engraver plan`` prints :func:`format_report` of :func:`plan_report` and draws
:func:`plot_plan`. The deviation is measured by :mod:`~engraver_ros.nc.distance`, the
rods' motion by :mod:`~engraver_ros.nc.rods` (head_only) or, for a plan in tcp, every
joint's (the gantry axes and the rods) by
:meth:`~engraver_ros.core.machine_kinematics.MachineKinematics.joint_motion_of_tool` of
each sample's :meth:`~engraver_ros.nc.planner.PlannedPath.tool_sample`.

Pure numpy (matplotlib only inside :func:`plot_plan`); no ROS.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.machine_kinematics import MachineKinematics
from ..core.params import MachineParams
from ..core.validate import FloatArray
from .distance import path_distance, programmed_path
from .geometry import Arc, Primitive, Still
from .moves import (
    ArcFeed,
    Dwell,
    Program,
    SpindleChange,
    StraightFeed,
    ToolChange,
    ToolLoad,
    Traverse,
)
from .rods import rod_motion_of_tips
from .run import ProgramRun

__all__ = [
    'PlanResult',
    'PlanSamples',
    'format_report',
    'plan_report',
    'plot_plan',
    'run_plan',
    'sample_plan',
]

#: A planned segment whose middle is further than this from the programmed path [m] is a
#: corner blend.
BLEND_OFF_PATH_M = 1.0e-9


# -- sampling the plan --------------------------------------------------------------------

@dataclass
class PlanSamples:
    """The planned tip motion at the control period, with its rods and its deviation."""

    time_s: FloatArray
    position_m: FloatArray
    velocity_m_s: FloatArray
    acceleration_m_s2: FloatArray
    segment: np.ndarray
    """Index of the planner's segment at each sample (-1: before the first)."""
    line: np.ndarray
    """Program line at each sample (0 before the first move)."""
    feed_m_s: FloatArray
    """The programmed feed of the move at each sample, capped by the machine's speed
    limit (a rapid: the limit; a dwell or a stop: the move's feed still)."""
    rod_length_m: FloatArray
    rod_velocity_m_s: FloatArray
    rod_acceleration_m_s2: FloatArray
    deviation_m: FloatArray
    """Distance of each sample from the programmed path [m]."""
    programmed: list[Primitive] = field(default_factory=list)
    mode: str = 'head_only'
    """The kinematics of the plan; the fields below are set in tcp only (None else)."""
    tilt_rad: FloatArray | None = None
    """(N, 2) the tool's tilts (alpha, beta) [rad]."""
    tilt_rate_rad_s: FloatArray | None = None
    tilt_acceleration_rad_s2: FloatArray | None = None
    gantry_m: FloatArray | None = None
    """(N, 2) the gantry's (x_g, y_g) [m]."""
    gantry_velocity_m_s: FloatArray | None = None
    gantry_acceleration_m_s2: FloatArray | None = None


def _move_feeds(program: Program, machine: MachineParams) -> dict[int, float]:
    feeds: dict[int, float] = {}
    vmax = machine.path_velocity_max_m_s
    for i, move in enumerate(program.moves):
        if isinstance(move, Traverse):
            feeds[i] = vmax
        elif isinstance(move, (StraightFeed, ArcFeed)):
            if move.feed_m_s is not None:
                feeds[i] = min(move.feed_m_s, vmax)
            elif isinstance(move, StraightFeed) and move.feed_rad_s is not None:
                feeds[i] = 0.0  # a pure rotary move: the tip stays
            else:
                assert move.duration_s is not None
                if isinstance(move, ArcFeed):
                    length = math.hypot(move.radius_m * move.angle_rad,
                                        float(np.dot(np.subtract(move.end_m, move.start_m),
                                                     move.normal)))
                else:
                    length = float(np.linalg.norm(np.subtract(move.end_m, move.start_m)))
                feeds[i] = min(length / move.duration_s, vmax) if move.duration_s > 0 else vmax
    return feeds


def sample_plan(run: ProgramRun, machine: MachineParams, rate_hz: float) -> PlanSamples:
    """Sample ``run``'s planned motion every 1 / ``rate_hz`` s from 0 to its end (the end
    included), as the trajectory generator does, with its rods and its deviation."""
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f'rate_hz must be a positive number, got {rate_hz!r}')
    path = run.path
    period = 1.0 / rate_hz
    duration = float(path.duration_s)
    if not math.isfinite(duration):
        raise ValueError('the planned motion has no end (held?)')
    count = math.floor(duration / period + 1e-9)
    times = np.arange(count + 1) * period
    if duration - times[-1] > 1e-12:
        times = np.append(times, duration)
    n = len(times)
    seg = np.empty(n, dtype=np.int64)
    s = np.empty(n)
    sv = np.empty(n)
    sa = np.empty(n)
    for i, t in enumerate(times.tolist()):
        seg[i], s[i], sv[i], sa[i] = path.path_state(t)
    pos = np.broadcast_to(np.array(run.program.start_m, dtype=float), (n, 3)).copy()
    vel = np.zeros((n, 3))
    acc = np.zeros((n, 3))
    for k in np.unique(seg).tolist():
        if k < 0:
            continue
        m = seg == k
        p, d1, d2 = path.segments[k].prim.eval_many(s[m])
        pos[m] = p
        vel[m] = d1 * sv[m, None]
        acc[m] = d1 * sa[m, None] + d2 * (sv[m] ** 2)[:, None]
    moves = np.array([sg.move for sg in path.segments] + [-1], dtype=np.int64)
    move_at = moves[seg]  # seg == -1 picks the trailing -1
    lines_of = np.array([mv.source.line for mv in run.program.moves] + [0], dtype=np.int64)
    feeds = _move_feeds(run.program, machine)
    feed_of = np.array([feeds.get(i, 0.0) for i in range(len(run.program.moves))] + [0.0])
    programmed = programmed_path(run.program)
    deviation = path_distance(pos, programmed) if programmed else np.zeros(n)
    if path.mode != 'tcp':
        lengths, rates, accels = rod_motion_of_tips(machine, pos, vel, acc)
        return PlanSamples(times, pos, vel, acc, seg, lines_of[move_at], feed_of[move_at],
                           lengths, rates, accels, deviation, programmed)
    # tcp: the tilts (linear in s within a move) and every joint's exact motion
    tilt0 = np.array([sg.tilt0 for sg in path.segments] + [path.program.start_tilt_rad],
                     dtype=float).reshape(-1, 2)
    dtilt = np.array([sg.dtilt for sg in path.segments] + [(0.0, 0.0)],
                     dtype=float).reshape(-1, 2)
    tilt1 = np.array([sg.tilt1 for sg in path.segments] + [path.program.start_tilt_rad],
                     dtype=float).reshape(-1, 2)
    ends = np.array([sg.length for sg in path.segments] + [math.inf])
    tilt = np.where((s >= ends[seg])[:, None], tilt1[seg], tilt0[seg] + s[:, None] * dtilt[seg])
    tilt_v = dtilt[seg] * sv[:, None]
    tilt_a = dtilt[seg] * sa[:, None]
    kin = MachineKinematics(machine, 'tcp')
    q = np.empty((n, 5))
    qd = np.empty((n, 5))
    qdd = np.empty((n, 5))
    for i in range(n):
        q[i], qd[i], qdd[i] = kin.joint_motion_of_tool(
            pos[i], vel[i], acc[i], float(tilt[i, 0]), float(tilt[i, 1]), tilt_v[i],
            tilt_a[i], check=False)
    return PlanSamples(times, pos, vel, acc, seg, lines_of[move_at], feed_of[move_at],
                       q[:, 2:], qd[:, 2:], qdd[:, 2:], deviation, programmed, 'tcp',
                       tilt, tilt_v, tilt_a, q[:, :2], qd[:, :2], qdd[:, :2])


# -- the report ---------------------------------------------------------------------------

_KINDS = ((Traverse, 'traverse'), (StraightFeed, 'straight_feed'), (ArcFeed, 'arc_feed'),
          (Dwell, 'dwell'), (SpindleChange, 'spindle_change'), (ToolChange, 'tool_change'),
          (ToolLoad, 'tool_load'))


def _f(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def _peak(values: FloatArray, limit: float, samples: PlanSamples, unit: str
          ) -> dict[str, Any]:
    i = int(np.argmax(values))
    peak = float(values[i])
    return {f'peak_{unit}': peak, f'limit_{unit}': float(limit), 'ratio': peak / limit,
            'time_s': float(samples.time_s[i]), 'line': int(samples.line[i])}


def _segment_counts(run: ProgramRun, programmed: list[Primitive]) -> dict[str, int]:
    """The planner's segments: lines, arcs and corner blends. A blend is told by its
    middle, off the programmed path (the trimmed lines and arcs lie on it)."""
    segs = run.path.segments
    if not segs:
        return {'total': 0, 'lines': 0, 'arcs': 0, 'blends': 0}
    mids = np.array([sg.prim.eval(0.5 * sg.prim.length)[0] for sg in segs])
    off = path_distance(mids, programmed) > BLEND_OFF_PATH_M
    arc = np.array([isinstance(sg.prim, Arc) for sg in segs])
    return {'total': len(segs), 'lines': int(np.sum(~arc & ~off)),
            'arcs': int(np.sum(arc & ~off)), 'blends': int(np.sum(off))}


def plan_report(run: ProgramRun, machine: MachineParams, rate_hz: float,
                samples: PlanSamples | None = None) -> dict[str, Any]:
    """What the planned program asks of the machine, sampled at the control period.

    Args:
        run: the planned program (:func:`~engraver_ros.nc.run.load_program_run`).
        machine: the machine it was planned for (its limits).
        rate_hz: the control rate [Hz]: the samples' period.
        samples: :func:`sample_plan`'s, when already made (else they are made here).

    Returns:
        A JSON-ready dict in SI units (the key names say which): the program (file,
        sha256, blocks, moves), the plan (segments, duration, length), the path's and each
        rod's peaks against the limits (rod figures exact, by the IK's derivatives in
        time), the largest deviation from the programmed path and where, the path modes.
    """
    smp = samples if samples is not None else sample_plan(run, machine, rate_hz)
    limits, extra = _limit_peaks(smp, machine)
    return {**_program_figures(run, smp, rate_hz), **limits,
            'deviation': _deviation(run, smp), **extra}


def _program_figures(run: ProgramRun, smp: PlanSamples, rate_hz: float) -> dict[str, Any]:
    """The report's program and plan: file, moves, segments, path modes, feeds, duration
    and lengths."""
    prog, path = run.program, run.path
    moves = {name: sum(isinstance(m, cls) for m in prog.moves) for cls, name in _KINDS}
    moves['total'] = len(prog.moves)
    segments = _segment_counts(run, smp.programmed)
    lengths: dict[str, float] = {'traverse': 0.0, 'feed': 0.0}
    for prim in smp.programmed:
        rapid = isinstance(prog.moves[prim.move], Traverse)
        lengths['traverse' if rapid else 'feed'] += prim.length
    motion = [m for m in prog.moves if isinstance(m, (Traverse, StraightFeed, ArcFeed))]
    modes = sorted({m.path.mode for m in motion})
    tolerances = sorted({m.path.tolerance_m for m in motion if m.path.mode == 'G64'})
    feeds = [m.feed_m_s for m in motion if not isinstance(m, Traverse) and m.feed_m_s]
    return {
        'program_file': prog.file,
        'program_sha256': prog.sha256,
        'work_offset_m': [float(x) for x in prog.work_offset_m],
        'start_m': [float(x) for x in prog.start_m],
        'rate_hz': float(rate_hz),
        'blocks': dict(prog.stats),
        'moves': moves,
        'segments': segments,
        'path_modes': modes,
        'g64_tolerance_m': max(tolerances) if tolerances else None,
        'g64_tolerances_m': tolerances,
        'feed_max_m_s': max(feeds) if feeds else None,
        'duration_s': float(path.duration_s),
        'samples': len(smp.time_s),
        'path_length_m': float(sum(sg.prim.length for sg in path.segments
                                   if type(sg.prim) is not Still)),  # tip moves only
        'programmed_length_m': lengths['traverse'] + lengths['feed'],
        'traverse_length_m': lengths['traverse'],
        'feed_length_m': lengths['feed'],
    }


def _limit_peaks(smp: PlanSamples, machine: MachineParams
                 ) -> tuple[dict[str, Any], dict[str, Any]]:
    """The path's and each rod's peaks against the limits, the largest ratio; and in tcp
    the gantry's and the tilts' figures (:func:`_tcp_report`)."""
    speed = np.linalg.norm(smp.velocity_m_s, axis=1)
    accel = np.linalg.norm(smp.acceleration_m_s2, axis=1)
    rods: dict[str, Any] = {}
    for i in range(3):
        rods[f'rod{i + 1}'] = {
            'length_min_m': float(smp.rod_length_m[:, i].min()),
            'length_max_m': float(smp.rod_length_m[:, i].max()),
            'velocity': _peak(np.abs(smp.rod_velocity_m_s[:, i]),
                              machine.rod_velocity_max_m_s, smp, 'm_s'),
            'acceleration': _peak(np.abs(smp.rod_acceleration_m_s2[:, i]),
                                  machine.rod_acceleration_max_m_s2, smp, 'm_s2'),
        }
    path_v = _peak(speed, machine.path_velocity_max_m_s, smp, 'm_s')
    path_a = _peak(accel, machine.path_acceleration_max_m_s2, smp, 'm_s2')
    rod_v = max(r['velocity']['ratio'] for r in rods.values())
    rod_a = max(r['acceleration']['ratio'] for r in rods.values())
    ratio_max = max(path_v['ratio'], path_a['ratio'], rod_v, rod_a)
    extra: dict[str, Any] = {}
    if smp.mode == 'tcp':
        extra = _tcp_report(smp, machine)
        ratio_max = max(ratio_max, extra['gantry_velocity_ratio'],
                        extra['gantry_acceleration_ratio'])
    return {
        'path_velocity': path_v,
        'path_acceleration': path_a,
        'rods': rods,
        'rod_velocity_ratio': rod_v,
        'rod_acceleration_ratio': rod_a,
        'limit_ratio_max': ratio_max,
    }, extra


def _deviation(run: ProgramRun, smp: PlanSamples) -> dict[str, Any]:
    """The largest deviation from the programmed path: its time, line and position."""
    prog = run.program
    j = int(np.argmax(smp.deviation_m))
    texts = {m.source.line: m.source.text for m in prog.moves}
    dev_line = int(smp.line[j])
    return {'max_m': _f(smp.deviation_m[j]), 'time_s': float(smp.time_s[j]),
            'line': dev_line, 'text': texts.get(dev_line, ''),
            'position_m': [float(x) for x in smp.position_m[j]]}


def _tcp_report(smp: PlanSamples, machine: MachineParams) -> dict[str, Any]:
    """tcp: the gantry axes' travel and peaks against their limits, the tilts' peaks."""
    assert smp.gantry_m is not None and smp.gantry_velocity_m_s is not None
    assert smp.gantry_acceleration_m_s2 is not None and smp.tilt_rad is not None
    assert smp.tilt_rate_rad_s is not None and smp.tilt_acceleration_rad_s2 is not None
    m = machine
    gantry: dict[str, Any] = {}
    for i, axis in enumerate('xy'):
        gantry[f'gantry_{axis}'] = {
            'position_min_m': float(smp.gantry_m[:, i].min()),
            'position_max_m': float(smp.gantry_m[:, i].max()),
            'travel_m': [float(getattr(m, f'gantry_{axis}_min_m')),
                         float(getattr(m, f'gantry_{axis}_max_m'))],
            'velocity': _peak(np.abs(smp.gantry_velocity_m_s[:, i]),
                              getattr(m, f'gantry_{axis}_velocity_max_m_s'), smp, 'm_s'),
            'acceleration': _peak(np.abs(smp.gantry_acceleration_m_s2[:, i]),
                                  getattr(m, f'gantry_{axis}_acceleration_max_m_s2'), smp,
                                  'm_s2'),
        }
    tilts: dict[str, Any] = {}
    for i, name in enumerate(('alpha', 'beta')):
        rate = np.abs(smp.tilt_rate_rad_s[:, i])
        accel = np.abs(smp.tilt_acceleration_rad_s2[:, i])
        tilts[name] = {'min_rad': float(smp.tilt_rad[:, i].min()),
                       'max_rad': float(smp.tilt_rad[:, i].max()),
                       'limit_rad': float(m.tilt_max_rad),
                       'rate_peak_rad_s': float(rate.max()),
                       'acceleration_peak_rad_s2': float(accel.max())}
    return {
        'kinematics': 'tcp',
        'gantry': gantry,
        'gantry_velocity_ratio': max(g['velocity']['ratio'] for g in gantry.values()),
        'gantry_acceleration_ratio': max(g['acceleration']['ratio'] for g in gantry.values()),
        'tilts': tilts,
    }


def format_report(report: dict[str, Any]) -> str:
    """Aligned lines of :func:`plan_report` (mm, mm/s, m/s^2 as a machinist reads them)."""
    r = report
    off = ' '.join(f'{a} {x * 1e3:.3f}' for a, x in zip('XYZ', r['work_offset_m'], strict=True))
    b, mv, sg = r['blocks'], r['moves'], r['segments']
    tol = r['g64_tolerances_m']
    modes = ', '.join(r['path_modes']) or '-'
    if tol:
        modes += ' P' + ' / P'.join(f'{t * 1e3:g}' for t in tol) + ' mm'
    feed = '-' if r['feed_max_m_s'] is None else f'{r["feed_max_m_s"] * 6e4:.1f} mm/min'
    lines = [
        f'program    {r["program_file"]}',
        f'sha256     {r["program_sha256"]}',
        *([f'machine    {r["machine_file"]}'] if r.get('machine_file') else []),
        f'blocks     {b.get("blocks", 0)} ({b.get("motion_blocks", 0)} motion, '
        f'{b.get("comments", 0)} comment(s), {b.get("deleted_blocks", 0)} deleted, '
        f'{b.get("zero_length_moves", 0)} zero-length move(s)), {b.get("lines", 0)} lines',
        f'moves      {mv["total"]}: {mv["traverse"]} traverse, {mv["straight_feed"]} straight '
        f'feed, {mv["arc_feed"]} arc feed, {mv["dwell"]} dwell, {mv["tool_change"]} tool '
        f'change, {mv["spindle_change"]} spindle',
        f'segments   {sg["total"]}: {sg["lines"]} line(s), {sg["arcs"]} arc(s), '
        f'{sg["blends"]} corner blend(s)',
        f'work       G54 offset {off} mm (base_link); path mode {modes}; feed max {feed}',
        f'path       {r["path_length_m"] * 1e3:.3f} mm planned, '
        f'{r["programmed_length_m"] * 1e3:.3f} mm programmed ({r["feed_length_m"] * 1e3:.3f} '
        f'feed, {r["traverse_length_m"] * 1e3:.3f} traverse)',
        f'duration   {r["duration_s"]:.3f} s ({r["samples"]} samples at {r["rate_hz"]:g} Hz)',
        '',
        f'{"peak":<28}{"value":>10}{"limit":>10}{"ratio":>8}{"at [s]":>10}{"line":>7}',
    ]

    def row(name: str, p: dict[str, Any], unit: str, scale: float) -> str:
        return (f'  {name:<26}{p[f"peak_{unit}"] * scale:10.3f}'
                f'{p[f"limit_{unit}"] * scale:10.3f}{p["ratio"]:8.3f}{p["time_s"]:10.3f}'
                f'{p["line"]:7d}')

    lines.append(row('path velocity [mm/s]', r['path_velocity'], 'm_s', 1e3))
    lines.append(row('path acceleration [m/s^2]', r['path_acceleration'], 'm_s2', 1.0))
    for name, rod in r['rods'].items():
        lines.append(row(f'{name} velocity [mm/s]', rod['velocity'], 'm_s', 1e3))
    for name, rod in r['rods'].items():
        lines.append(row(f'{name} acceleration [m/s^2]', rod['acceleration'], 'm_s2', 1.0))
    strokes = ', '.join(f'{name} {rod["length_min_m"] * 1e3:.2f} .. '
                        f'{rod["length_max_m"] * 1e3:.2f}' for name, rod in r['rods'].items())
    if r.get('kinematics') == 'tcp':
        for name, g in r['gantry'].items():
            lines.append(row(f'{name} velocity [mm/s]', g['velocity'], 'm_s', 1e3))
        for name, g in r['gantry'].items():
            lines.append(row(f'{name} acceleration [m/s^2]', g['acceleration'], 'm_s2', 1.0))
    lines.append(f'rod lengths [mm]: {strokes}')
    if r.get('kinematics') == 'tcp':
        travel = ', '.join(f'{name} {g["position_min_m"] * 1e3:.2f} .. '
                           f'{g["position_max_m"] * 1e3:.2f} (travel '
                           f'{g["travel_m"][0] * 1e3:g} .. {g["travel_m"][1] * 1e3:g})'
                           for name, g in r['gantry'].items())
        lines.append(f'kinematics tcp: gantry [mm]: {travel}')
        for name, tl in r['tilts'].items():
            lines.append(f'tilt {name}: {math.degrees(tl["min_rad"]):.3f} .. '
                         f'{math.degrees(tl["max_rad"]):.3f} deg (limit +-'
                         f'{math.degrees(tl["limit_rad"]):.3f}), rate peak '
                         f'{math.degrees(tl["rate_peak_rad_s"]):.3f} deg/s, acceleration '
                         f'peak {math.degrees(tl["acceleration_peak_rad_s2"]):.3f} deg/s^2')
    verdict = 'within' if r['limit_ratio_max'] <= 1.0 else 'BEYOND'
    lines.append(f'largest ratio to a limit: {r["limit_ratio_max"]:.3f} ({verdict} the limits)')
    d = r['deviation']
    where = f' at {d["time_s"]:.3f} s, line {d["line"]}' + (f' ({d["text"].strip()})'
                                                              if d['text'] else '')
    dev = '-' if d['max_m'] is None else f'{d["max_m"] * 1e3:.4f} mm'
    tol_txt = '' if r['g64_tolerance_m'] is None else \
        f' (G64 tolerance {r["g64_tolerance_m"] * 1e3:g} mm)'
    lines.append(f'deviation from the programmed path: max {dev}{where}{tol_txt}')
    return '\n'.join(lines)


# -- the figure ---------------------------------------------------------------------------

def plot_plan(run: ProgramRun, samples: PlanSamples, png_path: str | Path,
              machine: MachineParams | None = None) -> Path:
    """The programmed path (thin) and the planned one (coloured by speed) in the XY plane
    of program coordinates [mm], over a panel of speed against time with the feed limit.

    Args:
        run: the planned program.
        samples: :func:`sample_plan`'s.
        png_path: the PNG to write (its folder is made).
        machine: draws the machine's speed limit too.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    from ..analysis.figures import DPI, FIGSIZE_IN

    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 1, height_ratios=(3.0, 1.0))
    ax, axv = fig.add_subplot(grid[0]), fig.add_subplot(grid[1])
    off = np.array(run.program.work_offset_m, dtype=float)
    first = True
    for prim in samples.programmed:
        n = max(2, math.ceil(prim.length / 2e-4) + 1)
        if isinstance(prim, Arc):
            n = max(n, math.ceil(prim.angle / 0.02) + 1)
        p = (prim.eval_many(np.linspace(0.0, prim.length, n))[0] - off) * 1e3
        rapid = isinstance(run.program.moves[prim.move], Traverse)
        ax.plot(p[:, 0], p[:, 1], color='0.55', lw=0.6, ls=':' if rapid else '-',
                label='programmed' if first else None, zorder=1)
        first = False
    xy = (samples.position_m[:, :2] - off[:2]) * 1e3
    speed = np.linalg.norm(samples.velocity_m_s, axis=1) * 1e3
    if len(xy) > 1:
        seg = np.stack((xy[:-1], xy[1:]), axis=1)
        lc = LineCollection(list(seg), cmap='viridis', linewidths=1.4, zorder=2, label='planned')
        lc.set_array(0.5 * (speed[:-1] + speed[1:]))
        ax.add_collection(lc)
        fig.colorbar(lc, ax=ax, label='tip speed [mm/s]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.autoscale_view()
    ax.set_xlabel('X [mm] (program)')
    ax.set_ylabel('Y [mm] (program)')
    ax.set_title(f'{Path(run.program.file).name}: programmed and planned path '
                 f'({run.path.duration_s:.2f} s)')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best')
    axv.plot(samples.time_s, speed, color='tab:blue', lw=1.0, label='tip speed')
    axv.plot(samples.time_s, samples.feed_m_s * 1e3, color='tab:orange', lw=0.8,
             ls='--', label='feed (programmed, capped)')
    if machine is not None:
        axv.axhline(machine.path_velocity_max_m_s * 1e3, color='tab:red', lw=0.8, ls=':',
                    label='speed limit')
    axv.set_xlabel('time [s]')
    axv.set_ylabel('speed [mm/s]')
    axv.grid(True, alpha=0.3)
    axv.legend(loc='upper right', fontsize='small')
    target = Path(png_path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=DPI, format='png')
    return target


# -- `engraver plan` ----------------------------------------------------------------------

@dataclass
class PlanResult:
    """What :func:`run_plan` made: the report, its text and the files written."""

    report: dict[str, Any]
    text: str
    files: list[Path]


def run_plan(program: str, *, machine_file: str | None = None,
             work_offset_m: Sequence[float] | None = None, rate_hz: float = 1000.0,
             json_path: str | Path | None = None, png_path: str | Path | None = None,
             kinematics: str | None = None) -> PlanResult:
    """``engraver plan``: read, interpret and plan ``program``, report, write the files.

    Args:
        program: a path, or a name in config/programs.
        machine_file: a machine parameter file (default the config folder's machine.yaml).
        work_offset_m: G54 [m] (default :data:`~engraver_ros.nc.run.DEFAULT_WORK_OFFSET_M`).
        rate_hz: the control rate [Hz].
        json_path, png_path: where to write the report and the figure (None: not).
        kinematics: 'head_only' (the gantry at home) or 'tcp' (A/B words read; the
            gantry axes' peaks and the tilts reported too); None: the machine file's
            ``machine.kinematics``.

    Raises:
        FileNotFoundError: no such program or machine file; ConfigError: a bad machine
        file; ProgramError, PlanError: a bad program (named by file and line); OSError:
        a file cannot be written.
    """
    from ..core.params import load_machine_params
    from ..paths import config_file, program_file
    from .run import DEFAULT_WORK_OFFSET_M, load_program_run

    path = program_file(program)
    machine_path = config_file(machine_file or 'machine.yaml')
    machine = load_machine_params(machine_path)
    offset = DEFAULT_WORK_OFFSET_M if work_offset_m is None else tuple(work_offset_m)
    if kinematics is None:
        kinematics = machine.kinematics
    run = load_program_run({'file': str(path), 'work_offset_m': [float(x) for x in offset]},
                           machine, rate_hz, kinematics)
    samples = sample_plan(run, machine, rate_hz)
    report = {**plan_report(run, machine, rate_hz, samples), 'machine_file': str(machine_path)}
    text = format_report(report)
    files: list[Path] = []
    if json_path:
        target = Path(json_path)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps(report, indent=2) + '\n', encoding='utf-8')
        files.append(target)
    if png_path:
        files.append(plot_plan(run, samples, png_path, machine))
    if files:
        text += '\n\nwrote ' + ', '.join(str(f) for f in files)
    return PlanResult(report, text, files)
