"""Offline analysis of a run's bag: the signals aligned by sample stamp, and run metrics."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bagfile import BagError, read_messages, read_summary

__all__ = ['RunData', 'load_run', 'run_metrics']

NS_PER_S = 1_000_000_000


def stamp_of(time: Any) -> int:
    """A builtin_interfaces/Time (sec, nanosec) in nanoseconds."""
    return int(time.sec) * NS_PER_S + int(time.nanosec)


@dataclass(frozen=True)
class RunData:
    """A run's signals at the plant's sample times (the stamps present in every stream)."""

    time_s: np.ndarray
    """(N,) sample times [s]."""
    tip_reference: np.ndarray
    """(N, 3) reference tip position [m]."""
    tip: np.ndarray
    """(N, 3) true tip position [m]."""
    rod_forces: np.ndarray
    """(N, 3) commanded rod forces [N]."""
    rod_lengths: np.ndarray
    """(N, 3) measured rod lengths [m]."""
    custom_data: dict[str, str] = field(default_factory=dict)

    @property
    def tip_error(self) -> np.ndarray:
        """(N, 3) reference minus true tip position [m]."""
        return np.asarray(self.tip_reference - self.tip)


def _by_stamp(path: Path, topic: str, value: Any) -> dict[int, Any]:
    return {stamp_of(msg.header.stamp): value(msg) for _, msg in read_messages(path, topic)}


def load_run(path: str | Path) -> RunData:
    """Read a bag written by bag_recorder (or any bag with the same topics).

    Raises:
        BagError: the path is not a readable bag, or it lacks a needed topic.
    """
    bag = Path(path)
    summary = read_summary(bag)
    refs = _by_stamp(bag, 'tip/reference', lambda m: (
        m.points[0].transforms[0].translation.x, m.points[0].transforms[0].translation.y,
        m.points[0].transforms[0].translation.z))
    tips = _by_stamp(bag, 'tip/state', lambda m: (m.point.x, m.point.y, m.point.z))
    forces = _by_stamp(bag, 'rod_forces/command', lambda m: tuple(m.effort))
    states = _by_stamp(bag, 'joint_states', lambda m: tuple(m.position))
    stamps = sorted(set(refs) & set(tips) & set(forces) & set(states))
    if not stamps:
        raise BagError(f'{bag}: no sample has a reference, a tip state, a state and a command')
    return RunData(time_s=np.array(stamps, dtype=float) / NS_PER_S,
                   tip_reference=np.array([refs[s] for s in stamps]),
                   tip=np.array([tips[s] for s in stamps]),
                   rod_forces=np.array([forces[s] for s in stamps]),
                   rod_lengths=np.array([states[s] for s in stamps]),
                   custom_data=summary.custom_data)


def run_metrics(path: str | Path, settle_s: float | None = None) -> dict[str, Any]:
    """Tip error RMS and max (whole run and after ``settle_s``), rod force range.

    Args:
        settle_s: start of the settled window [s]; default 3 s, or half a shorter run.
    """
    run = load_run(path)
    end = float(run.time_s[-1])
    settle = min(3.0, 0.5 * end) if settle_s is None else settle_s
    norm = np.linalg.norm(run.tip_error, axis=1)
    late = norm[run.time_s >= settle]
    if late.size == 0:
        late = norm[-1:]
    return {
        'law': run.custom_data.get('law', ''),
        'scenario': run.custom_data.get('scenario', ''),
        'samples': int(run.time_s.size),
        'settle_s': settle,
        'tip_error_rms_m': float(np.sqrt(np.mean(norm ** 2))),
        'tip_error_max_m': float(np.max(norm)),
        'settled_tip_error_rms_m': float(np.sqrt(np.mean(late ** 2))),
        'settled_tip_error_max_m': float(np.max(late)),
        'rod_force_min_n': float(np.min(run.rod_forces)),
        'rod_force_max_n': float(np.max(run.rod_forces)),
    }


def last_status(path: str | Path, node: str) -> dict[str, str]:
    """The values of the last /diagnostics status a node published in the bag.

    Raises:
        BagError: the bag has no /diagnostics, or none from ``node``.
    """
    values: dict[str, str] | None = None
    for _, msg in read_messages(Path(path), '/diagnostics'):
        for status in msg.status:
            if status.hardware_id == node:
                values = {kv.key: kv.value for kv in status.values}
                values['level'] = str(status.level)
                values['message'] = status.message
    if values is None:
        raise BagError(f'{path}: no /diagnostics status from {node}')
    return values
