"""Animation of a run from its bag alone: the machine and the tip path, as a GIF or MP4.

The machine (gantry, rods, platforms, tool; :mod:`engraver_ros.viz.geometry`) is drawn
from /joint_states by joint name, the engraving (a run with a workpiece) from
/workpiece/markers as it grows, the machine's parameters from the bag's custom_data key
``machine`` (the plant's ``machine_json`` report, written by bag_recorder), the
programmed path from /tip/reference and the true one from /tip/state. Frames are sampled
in sim time (the messages' stamps): one every ``every_s`` = ``speed / fps`` seconds, so a
7 s run at 30 fps and speed 1 is 210 frames that play in 7 s. matplotlib (Agg, no
pyplot), imported when drawing.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError

from ..bag import BagError, check_bag_dir, read_metadata
from ..contract import NS_PER_S, stamp_ns
from ..core.kinematics import WorkspaceError
from ..core.machine_kinematics import MachineKinematics
from ..core.params import ConfigError, MachineParams
from ..viz.geometry import MachineGeometry, machine_geometry
from .report import analysis_dir

__all__ = ['ANIMATION_NAME', 'GANTRY_JOINTS', 'MACHINE_KEY', 'ROD_JOINTS', 'BagMotion',
           'SurfacePatch', 'animate_bag', 'frame_times', 'load_motion', 'main']

#: custom_data key holding the machine's parameters as JSON (bag_recorder's name for the
#: plant's ``machine_json`` report).
MACHINE_KEY = 'machine'
#: Joint names of the gantry and of the rods in /joint_states.
GANTRY_JOINTS = ('gantry_x', 'gantry_y')
ROD_JOINTS = ('rod_1', 'rod_2', 'rod_3')
#: File name of the default output, in the bag's analysis folder ``<bag>.analysis``.
ANIMATION_NAME = 'animation.gif'
#: Output formats by suffix.
FORMATS = ('.gif', '.mp4')

_TOPICS = ('/joint_states', '/tip/reference', '/tip/state', '/workpiece/markers')


@dataclass(frozen=True)
class SurfacePatch:
    """One tile of the engraving as the plant sent it at ``time_s`` [s]: the centres
    (n, 2) [m] and depths below the top face (n,) [m] of its cut squares."""

    time_s: float
    tile: int
    xy: np.ndarray
    depth: np.ndarray


def _patches(msg: Any, top: float | None) -> tuple[list[SurfacePatch], float | None]:
    """The tiles of one workpiece/markers array (the stock's CUBE gives the top face)."""
    out = []
    for m in msg.markers:
        if m.ns == 'workpiece':
            top = float(m.pose.position.z + 0.5 * m.scale.z)
        elif m.ns == 'workpiece_cut' and top is not None:
            pts = np.array([(p.x, p.y, p.z) for p in m.points], dtype=float).reshape(-1, 6, 3)
            out.append(SurfacePatch(_stamp_s(m), int(m.id), pts[:, :, :2].mean(axis=1),
                                    top - pts[:, 0, 2]))
    return out, top


@dataclass(frozen=True)
class BagMotion:
    """What the animation draws, read from a bag (times are sim times [s])."""

    params: MachineParams
    """The machine the plant ran (custom_data ``machine``)."""
    state_time_s: np.ndarray
    """(N,) stamps of the joint states used, increasing [s]."""
    joints: np.ndarray
    """(N, 5) joints (x_g, y_g, L1, L2, L3) [m]; x_g = y_g = 0 without gantry joints."""
    has_gantry: bool
    """Whether /joint_states names gantry_x and gantry_y (else the gantry is at home)."""
    reference_time_s: np.ndarray
    """(M,) stamps of /tip/reference [s]."""
    reference: np.ndarray
    """(M, 3) programmed tip positions [m] (the message's frame: world, or base_link of a
    head-only run, the same there)."""
    tip_time_s: np.ndarray | None
    """(K,) stamps of /tip/state [s], or None when the bag has none."""
    tip: np.ndarray | None
    """(K, 3) true tip positions [m], or None when the bag has none."""
    skipped_states: int = 0
    """/joint_states messages left out (a joint missing, lengths differ, not finite, or a
    stamp not after the previous one)."""
    surface: tuple[SurfacePatch, ...] = ()
    """The engraving's tiles in time order (none without /workpiece/markers)."""

    @property
    def duration_s(self) -> float:
        """Sim time the states cover: last stamp - first + one sample period [s]."""
        t = self.state_time_s
        if len(t) < 2:
            return 0.0
        return float(t[-1] - t[0] + np.median(np.diff(t)))


def _stamp_s(msg: Any) -> float:
    stamp = msg.header.stamp
    return stamp_ns(stamp) / NS_PER_S


def _machine(bag: Path) -> MachineParams:
    custom = read_metadata(bag).get('custom_data') or {}
    if MACHINE_KEY not in custom:
        raise BagError(f'bag {bag} has no machine parameters: its metadata custom_data lacks '
                       f'{MACHINE_KEY!r} (the plant\'s machine_json report, written by '
                       'bag_recorder)')
    try:
        values = json.loads(str(custom[MACHINE_KEY]))
        if not isinstance(values, dict):
            raise ValueError('not a JSON object')
        return MachineParams.from_mapping(values, source=f'{bag} custom_data {MACHINE_KEY}')
    except ConfigError:
        raise
    except ValueError as err:
        raise BagError(f'bag {bag}: custom_data {MACHINE_KEY!r} is not the machine\'s JSON '
                       f'({err})') from err


def load_motion(bag_dir: str | Path) -> BagMotion:
    """Read the joint states, tip reference, tip state and machine of a bag (one pass).

    Joint positions are taken by name: gantry_x, gantry_y, rod_1..3; a bag from before the
    5-DOF graph names only rod_1..3, and then the gantry is at home (``has_gantry`` False).

    Raises:
        BagError: not a readable bag, no /joint_states or /tip/reference, no usable joint
            state, or no (or bad) custom_data ``machine``.
        ConfigError: custom_data ``machine`` holds an invalid machine.
    """
    bag = Path(bag_dir)
    check_bag_dir(bag)
    params = _machine(bag)
    states: list[tuple[float, list[float]]] = []
    refs: list[tuple[float, tuple[float, float, float]]] = []
    tips: list[tuple[float, tuple[float, float, float]]] = []
    has_gantry: bool | None = None
    skipped = 0
    surface: list[SurfacePatch] = []
    top: float | None = None
    try:
        with AnyReader([bag]) as reader:
            names = sorted({c.topic for c in reader.connections})
            for topic in _TOPICS[:2]:
                if topic not in names:
                    raise BagError(f'bag {bag} has no topic {topic}, which the animation '
                                   f'needs (topics: {", ".join(names) or "none"})')
            connections = [c for c in reader.connections if c.topic in _TOPICS]
            for connection, _, raw in reader.messages(connections=connections):
                msg: Any = reader.deserialize(raw, connection.msgtype)
                if connection.topic == '/joint_states':
                    joint_names = list(msg.name)
                    if has_gantry is None:
                        has_gantry = all(n in joint_names for n in GANTRY_JOINTS)
                    wanted = (GANTRY_JOINTS if has_gantry else ()) + ROD_JOINTS
                    position = list(msg.position)
                    if len(position) != len(joint_names) \
                            or not all(n in joint_names for n in wanted):
                        skipped += 1
                        continue
                    values = [float(position[joint_names.index(n)]) for n in wanted]
                    if not has_gantry:
                        values = [0.0, 0.0, *values]
                    if not all(math.isfinite(v) for v in values) \
                            or (states and _stamp_s(msg) <= states[-1][0]):
                        skipped += 1
                        continue
                    states.append((_stamp_s(msg), values))
                elif connection.topic == '/workpiece/markers':
                    patches, top = _patches(msg, top)
                    surface += patches
                elif connection.topic == '/tip/reference':
                    if msg.points and msg.points[0].transforms:
                        tr = msg.points[0].transforms[0].translation
                        refs.append((_stamp_s(msg), (tr.x, tr.y, tr.z)))
                else:  # a PoseStamped (a PointStamped in bags of the head alone)
                    pose = getattr(msg, 'pose', None)
                    pt = msg.point if pose is None else pose.position
                    tips.append((_stamp_s(msg), (pt.x, pt.y, pt.z)))
    except BagError:
        raise
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError, AttributeError) as err:
        raise BagError(f'{bag} is not a readable bag: {err}') from err
    if not states:
        raise BagError(f'bag {bag}: no /joint_states message names rod_1, rod_2, rod_3 with '
                       'finite positions')
    if not refs:
        raise BagError(f'bag {bag}: no /tip/reference message has a tip position')
    refs.sort(key=lambda r: r[0])
    tips.sort(key=lambda r: r[0])
    return BagMotion(
        params=params, state_time_s=np.array([s[0] for s in states]),
        joints=np.array([s[1] for s in states], dtype=float), has_gantry=bool(has_gantry),
        reference_time_s=np.array([r[0] for r in refs]),
        reference=np.array([r[1] for r in refs], dtype=float),
        tip_time_s=np.array([t[0] for t in tips]) if tips else None,
        tip=np.array([t[1] for t in tips], dtype=float) if tips else None,
        skipped_states=skipped, surface=tuple(sorted(surface, key=lambda p: p.time_s)))


def frame_times(motion: BagMotion, every_s: float) -> np.ndarray:
    """Sim times of the frames: the first state's stamp, then one every ``every_s`` [s]
    while inside the run's duration (:attr:`BagMotion.duration_s`); at least one frame."""
    t0 = float(motion.state_time_s[0])
    n = max(1, math.floor(motion.duration_s / every_s + 1e-9))
    return np.asarray(t0 + every_s * np.arange(n))


def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0.0:
        raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    return float(value)


def _check_output(out: Path) -> str:
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f'out_path {out} must end in {" or ".join(FORMATS)}')
    if suffix == '.mp4':
        from matplotlib.animation import FFMpegWriter

        if not FFMpegWriter.isAvailable():
            raise ValueError(f'out_path {out}: writing MP4 needs ffmpeg, which is not '
                             'installed (no ffmpeg on PATH); install it, or write a GIF '
                             f'instead (-o {out.with_suffix(".gif").name})')
    return suffix


def _geometries(motion: BagMotion, times: np.ndarray) -> list[MachineGeometry]:
    """The machine at each frame time: the latest joint state at or before it."""
    kin = MachineKinematics(motion.params)
    rows = np.searchsorted(motion.state_time_s, times, side='right') - 1
    out = []
    for row in np.maximum(rows, 0):
        try:
            out.append(machine_geometry(motion.params, motion.joints[row], kinematics=kin))
        except WorkspaceError as err:
            raise BagError(f'joint state at t = {motion.state_time_s[row]:.6f} s: no head '
                           f'pose ({err})') from err
    return out


def _limits(geoms: list[MachineGeometry], motion: BagMotion
            ) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    frame = geoms[0].frame
    zs = [motion.reference[:, 2], np.array([g.tool_tip[2] for g in geoms])]
    if motion.tip is not None:
        zs.append(motion.tip[:, 2])
    zmin = float(min(np.min(z) for z in zs)) - 0.05
    return ((float(frame[:, 0].min()), float(frame[:, 0].max())),
            (float(frame[:, 1].min()), float(frame[:, 1].max())), (min(zmin, -0.1), 0.1))


def animate_bag(bag_dir: str | Path, out_path: str | Path | None = None, fps: float = 30.0,
                every_s: float | None = None, speed: float = 1.0,
                max_frames: int | None = None, dpi: float = 80.0,
                figsize_in: tuple[float, float] = (9.6, 4.8),
                log: Callable[[str], None] = print) -> Path:
    """Write an animation of the run in a bag: the machine in 3D and the tip path from above.

    Args:
        bag_dir: the bag's folder.
        out_path: a ``.gif`` (Pillow) or ``.mp4`` (needs ffmpeg) file; None writes
            ``<bag>.analysis/animation.gif``.
        fps: frames per second of the output [1/s].
        every_s: sim time between frames [s]; None means ``speed / fps``.
        speed: sim seconds per second of playback (with ``every_s`` None).
        max_frames: the most frames written: the first ``max_frames`` (the animation then
            ends early, and says so); None: every frame.
        dpi: resolution [dots per inch]; figsize_in: figure size [in].
        log: where the notes go (the gantry at home, frames capped, the file written).

    Returns:
        The file written.

    Raises:
        ValueError: an argument is out of range (named), the suffix is neither .gif nor
            .mp4, or .mp4 without ffmpeg.
        BagError: the bag is not readable or lacks what the animation needs (named).
        ConfigError: the bag's machine parameters are invalid.
        OSError: the file cannot be written.
    """
    fps = _positive(fps, 'fps')
    speed = _positive(speed, 'speed')
    step_s = speed / fps if every_s is None else _positive(every_s, 'every_s')
    dpi = _positive(dpi, 'dpi')
    if max_frames is not None and (isinstance(max_frames, bool)
                                   or not isinstance(max_frames, int) or max_frames < 1):
        raise ValueError(f'max_frames must be an integer >= 1 or None, got {max_frames!r}')
    bag = Path(bag_dir)
    out = analysis_dir(bag) / ANIMATION_NAME if out_path is None else Path(out_path)
    suffix = _check_output(out)
    motion = load_motion(bag)
    if not motion.has_gantry:
        log(f'{bag}: /joint_states has no gantry_x, gantry_y (a bag from before the 5-DOF '
            'graph): the gantry is drawn at home (0, 0)')
    if motion.skipped_states:
        log(f'{bag}: {motion.skipped_states} /joint_states messages left out (a joint '
            'missing, non-finite, or a stamp not after the previous one)')
    times = frame_times(motion, step_s)
    if max_frames is not None and len(times) > max_frames:
        log(f'{bag}: {len(times)} frames capped at max_frames = {max_frames}: the animation '
            f'ends at t = {times[max_frames - 1] - times[0]:.3f} s of the run\'s '
            f'{motion.duration_s:.3f} s')
        times = times[:max_frames]
    if motion.tip is None:
        log(f'{bag}: no /tip/state: the true tip path is the forward kinematics\' tip at '
            'the frames')
    geoms = _geometries(motion, times)
    out.parent.mkdir(parents=True, exist_ok=True)
    _render(bag, motion, times, geoms, out, suffix, fps, dpi, figsize_in)
    log(f'wrote {out} ({len(times)} frames at {fps:g} fps, {step_s:g} s of sim time each)')
    return out


def _machine_axes(ax: Any, geoms: list[MachineGeometry], motion: BagMotion) -> None:
    """The 3D axes' limits, labels and view, and what does not move: frame, rails, travel,
    the reference path."""
    from matplotlib.ticker import MaxNLocator

    (x0, x1), (y0, y1), (z0, z1) = _limits(geoms, motion)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_zlim(z0, z1)
    ax.set_box_aspect((x1 - x0, y1 - y0, z1 - z0))
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.view_init(elev=22.0, azim=-60.0)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    g0 = geoms[0]
    ax.plot(*g0.frame.T, color='0.55', lw=1.2)
    for rail in g0.rails:
        ax.plot(*rail.T, color='0.35', lw=2.0)
    ax.plot(*g0.travel.T, color='0.7', lw=0.8, ls=':')
    ax.plot(*motion.reference.T, color='tab:blue', lw=0.8, ls='--', label='reference')


@dataclass(frozen=True)
class _MachineLines:
    """The 3D lines that move: the machine's parts and the tip's trail."""

    bridge: Any
    carriage: Any
    static: Any
    rods: list[Any]
    chain: Any
    moving: Any
    tool: Any
    trail: Any

    @classmethod
    def add(cls, ax: Any) -> _MachineLines:
        """Empty lines on ``ax``, in drawing order."""

        def line(**kw: Any) -> Any:
            return ax.plot([], [], [], **kw)[0]

        return cls(bridge=line(color='tab:gray', lw=3.0),
                   carriage=line(color='tab:blue', lw=1.5),
                   static=line(color='0.25', lw=1.5),
                   rods=[line(color='tab:orange', lw=3.0) for _ in range(3)],
                   chain=line(color='0.5', lw=1.5),
                   moving=line(color='tab:green', lw=1.5),
                   tool=line(color='tab:red', lw=2.0),
                   trail=line(color='tab:purple', lw=1.0, label='tip'))

    def show(self, g: MachineGeometry) -> None:
        """The machine's parts at one frame (the trail is the caller's)."""
        self.bridge.set_data_3d(*g.bridge.T)
        self.carriage.set_data_3d(*g.carriage.T)
        self.static.set_data_3d(*g.static_circle.T)
        for i, rod in enumerate(self.rods):
            rod.set_data_3d(*g.rods[i].T)
        self.chain.set_data_3d(*g.chain.T)
        self.moving.set_data_3d(*g.platform_circle.T)
        self.tool.set_data_3d(*g.tool.T)

    def artists(self) -> list[Any]:
        return [self.bridge, self.carriage, self.static, *self.rods, self.chain, self.moving,
                self.tool, self.trail]


def _top_axes(top: Any, ref: np.ndarray, tip_xyz: np.ndarray) -> tuple[Any, Any]:
    """The view from above: the reference path, limits around it and the tip's path,
    labels; returns the tip's trail and its marker (empty)."""
    top.plot(ref[:, 0], ref[:, 1], color='tab:blue', lw=0.8, ls='--', label='reference')
    top_trail = top.plot([], [], color='tab:purple', lw=1.0, label='tip')[0]
    top_tip = top.plot([], [], 'o', color='tab:red', ms=4)[0]
    pts = np.vstack((ref[:, :2], tip_xyz[:, :2]))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.05 * float(max(hi - lo)) + 1e-3
    top.set_xlim(lo[0] - pad, hi[0] + pad)
    top.set_ylim(lo[1] - pad, hi[1] + pad)
    top.set_aspect('equal')
    top.set_xlabel('x [m]')
    top.set_ylabel('y [m]')
    top.set_title('tip path, from above', fontsize='medium')
    top.legend(loc='upper right', fontsize='small')
    top.grid(True, lw=0.3)
    return top_trail, top_tip


class _Engraving:
    """The engraving in the view from above, under the path, as the patches arrive."""

    def __init__(self, fig: Any, top: Any, surface: Sequence[SurfacePatch]) -> None:
        deepest = max(float(p.depth.max()) for p in surface if p.depth.size) \
            if any(p.depth.size for p in surface) else 1e-3
        self.cut = top.scatter(np.zeros(0), np.zeros(0), c=np.zeros(0), s=1.0, marker='s',
                               cmap='copper_r', vmin=0.0, vmax=deepest * 1e3, linewidths=0,
                               zorder=0)
        fig.colorbar(self.cut, ax=top, shrink=0.6, label='cut depth [mm]')
        self.surface = surface
        self.shown: dict[int, SurfacePatch] = {}  # the latest patch of each tile
        self.sent = 0  # patches drawn so far

    def show(self, time_s: float) -> Any:
        """Add the patches sent by ``time_s`` [s]; returns the scatter."""
        start = self.sent
        while self.sent < len(self.surface) and self.surface[self.sent].time_s <= time_s:
            patch = self.surface[self.sent]
            self.shown[patch.tile] = patch
            self.sent += 1
        if self.sent != start and self.shown:
            self.cut.set_offsets(np.vstack([p.xy for p in self.shown.values()]))
            self.cut.set_array(np.concatenate([p.depth for p in self.shown.values()]) * 1e3)
        return self.cut


def _render(bag: Path, motion: BagMotion, times: np.ndarray, geoms: list[MachineGeometry],
            out: Path, suffix: str, fps: float, dpi: float,
            figsize_in: tuple[float, float]) -> None:
    """Draw the frames into ``out`` (FuncAnimation, PillowWriter or FFMpegWriter)."""
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize_in, dpi=dpi)
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(1, 2, width_ratios=(3.0, 2.0), left=0.0, right=0.97,
                            bottom=0.1, top=0.88, wspace=0.3)
    ax = fig.add_subplot(grid[0, 0], projection='3d')
    top = fig.add_subplot(grid[0, 1])
    _machine_axes(ax, geoms, motion)
    tips_at_frames = np.array([g.tool_tip for g in geoms])
    tip_t, tip_xyz = ((motion.tip_time_s, motion.tip) if motion.tip is not None
                      and motion.tip_time_s is not None else (times, tips_at_frames))
    lines = _MachineLines.add(ax)
    ax.legend(loc='upper left', fontsize='small')
    title = fig.suptitle('')
    top_trail, top_tip = _top_axes(top, motion.reference, tip_xyz)
    gantry_note = '' if motion.has_gantry else ' (no gantry joints: gantry at home)'
    t_start = float(times[0])
    engraving = _Engraving(fig, top, motion.surface) if motion.surface else None

    def draw(k: int) -> list[Any]:
        g = geoms[k]
        lines.show(g)
        n = int(np.searchsorted(tip_t, times[k], side='right'))
        path = tip_xyz[:max(n, 1)]
        lines.trail.set_data_3d(*path.T)
        top_trail.set_data(path[:, 0], path[:, 1])
        top_tip.set_data([g.tool_tip[0]], [g.tool_tip[1]])
        title.set_text(f'{bag.name}   t = {times[k] - t_start:6.3f} s{gantry_note}')
        artists = [*lines.artists(), top_trail, top_tip, title]
        if engraving is not None:
            artists.append(engraving.show(times[k]))
        return artists

    anim = FuncAnimation(fig, draw, frames=len(times), blit=False, repeat=False)
    rate: Any = fps  # the writers take any positive frame rate (typed int)
    writer = PillowWriter(fps=rate) if suffix == '.gif' else FFMpegWriter(fps=rate)
    anim.save(str(out), writer=writer, dpi=dpi)


#: What ``engraver animate`` does (its --help).
DESCRIPTION = ('Animate a run from its bag: the machine (gantry, rods, platform, tool), the '
               'tip path, reference and true, and with a workpiece the engraving as it grows. '
               'Exit code 2 for a bad bag.')


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='engraver animate', description=DESCRIPTION)
    add_arguments(parser)
    return parser


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``engraver animate`` (the CLI's subcommand and this module's own)."""
    parser.add_argument('bag', type=Path, help='the bag folder')
    parser.add_argument('-o', '--out', type=Path, default=None,
                        help=f'output .gif or .mp4 (mp4 needs ffmpeg); default '
                             f'<bag>.analysis/{ANIMATION_NAME}')
    parser.add_argument('--fps', type=float, default=30.0,
                        help='frames per second of the output (default 30)')
    parser.add_argument('--speed', type=float, default=1.0,
                        help='sim seconds per second of playback (default 1)')
    parser.add_argument('--every', type=float, default=None, dest='every_s',
                        help='sim time between frames [s] (default speed / fps)')
    parser.add_argument('--max-frames', type=int, default=None,
                        help='write at most the first N frames')
    parser.add_argument('--dpi', type=float, default=80.0, help='resolution (default 80)')


def main(argv: Sequence[str] | None = None) -> int:
    """``engraver animate BAG [-o OUT.gif] [--fps F] [--max-frames N]``; 2 on a bad bag."""
    return run(_parser().parse_args(argv))


def run(args: argparse.Namespace) -> int:
    """Run ``engraver animate`` with parsed arguments (see :func:`add_arguments`)."""
    try:
        animate_bag(args.bag, args.out, fps=args.fps, every_s=args.every_s, speed=args.speed,
                    max_frames=args.max_frames, dpi=args.dpi)
    except (ValueError, OSError) as err:  # BagError, ConfigError are ValueErrors
        print(f'engraver: error: {err}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
