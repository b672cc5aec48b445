"""Contour error of a part program's run: the true tip's distance from the programmed path."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..bagfile import read_messages
from .series import RunData, stamp_of

__all__ = ['ContourError', 'contour_error', 'contour_metrics']


@dataclass(frozen=True)
class ContourError:
    """Per sample of a program's run: the distance of the true tip from the programmed
    path [m] and the program line executed (from nc/status)."""

    time_s: np.ndarray
    distance_m: np.ndarray
    line: np.ndarray
    program_file: str
    work_offset_m: tuple[float, float, float]
    programmed: list[Any]
    """The programmed path's primitives (engraver_ros.nc.geometry), base_link [m]."""


def contour_error(run: RunData) -> ContourError | None:
    """The run's contour error, or None when its bag holds no program.

    The program comes from the bag alone: its text (custom_data ``program_text``), read
    with the machine of the bag (custom_data ``machine``: its tool table, tolerance and
    home tip, where the program starts) and the work offset the run used.

    Raises:
        ValueError: the bag names a program but lacks its text (``program_text_missing``
            says why), or the text no longer parses (a changed interpreter).
    """
    data = run.custom_data
    if 'program_sha256' not in data:
        return None
    if 'work_offset_m' not in data:
        raise ValueError(f'{run.path}: the bag names program {data.get("program")} but not '
                         'the work offset it ran with (custom_data work_offset_m)')
    if 'program_text' not in data:
        raise ValueError(f'{run.path}: the bag names program {data.get("program")} but holds '
                         f'no text of it ({data.get("program_text_missing", "not recorded")})')
    from ..core import MachineParams
    from ..nc.distance import path_distance, programmed_path
    from ..nc.interpreter import parse_program
    from ..nc.run import machine_interpreter_config

    machine = MachineParams.from_mapping(json.loads(data['machine']), source=f'{run.path}')
    offset = tuple(float(x) for x in json.loads(data['work_offset_m']))
    config = machine_interpreter_config(machine, offset, machine.kinematics)
    program = parse_program(data['program_text'], config, data.get('program', '<bag>'))
    prims = programmed_path(program)
    distance = path_distance(run.tip, prims) if prims else np.zeros(len(run.time_s))
    # the line of each sample: the newest nc/status at or before its stamp
    status = sorted((stamp_of(m.header.stamp), int(_value(m, 'line')))
                    for _, m in read_messages(run.path, 'nc/status')) if run.path else []
    lines = np.zeros(len(run.time_s), dtype=int)
    if status:
        stamps = np.array([s for s, _ in status], dtype=np.int64)
        values = np.array([v for _, v in status])
        sample_ns = np.round(run.time_s * 1e9).astype(np.int64)
        index = np.searchsorted(stamps, sample_ns, side='right') - 1
        lines = np.where(index >= 0, values[np.maximum(index, 0)], 0)
    return ContourError(run.time_s, distance, lines, program.file,
                        offset, prims)  # type: ignore[arg-type]


def _value(msg: Any, key: str) -> str:
    for kv in msg.status[0].values:
        if kv.key == key:
            return str(kv.value)
    raise ValueError(f'nc/status without {key}')


def contour_metrics(run: RunData, settle_s: float) -> dict[str, Any] | None:
    """``contour``: max and RMS of the contour error (whole run, and from ``settle_s`` on
    [s]), where the largest is (time, line), and per program line (max, RMS, samples)."""
    c = contour_error(run)
    if c is None:
        return None
    d = c.distance_m
    late = c.time_s >= settle_s
    k = int(np.argmax(d))
    per_line: dict[str, dict[str, float | int]] = {}
    for line in np.unique(c.line):
        sel = c.line == line
        per_line[str(int(line))] = {'max_m': float(np.max(d[sel])),
                                    'rms_m': float(np.sqrt(np.mean(d[sel] ** 2))),
                                    'samples': int(np.count_nonzero(sel))}
    return {
        'program': c.program_file,
        'work_offset_m': list(c.work_offset_m),
        'max_m': float(d[k]),
        'rms_m': float(np.sqrt(np.mean(d ** 2))),
        'max_time_s': float(c.time_s[k]),
        'max_line': int(c.line[k]),
        'settled_max_m': float(np.max(d[late])) if late.any() else None,
        'settled_rms_m': float(np.sqrt(np.mean(d[late] ** 2))) if late.any() else None,
        'per_line': per_line,
    }
