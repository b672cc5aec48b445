"""The part program a bag ran: its text read again with the bag's machine, and the program
line of each sample (from nc/status)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..bag import read_messages
from ..core.params import MachineParams
from ..nc.moves import Program
from .series import status_line

__all__ = ['BagProgram', 'bag_program', 'read_status', 'sample_lines']


@dataclass(frozen=True)
class BagProgram:
    """The program of a bag, interpreted as the run did, and the machine it ran on."""

    program: Program
    machine: MachineParams
    work_offset_m: tuple[float, float, float]


def bag_program(custom_data: Mapping[str, str], source: str = '<bag>') -> BagProgram | None:
    """The program of a bag's ``custom_data`` (of the bag at ``source``), or None when it
    holds no program.

    The program comes from the bag alone: its text (custom_data ``program_text``), read
    with the machine of the bag (custom_data ``machine``: its tool table, tolerance and
    home tip, where the program starts) and the work offset the run used.

    Raises:
        ValueError: the bag names a program but lacks its text (``program_text_missing``
            says why) or its work offset, or the text no longer parses (a changed
            interpreter).
    """
    data = custom_data
    if 'program_sha256' not in data:
        return None
    if 'work_offset_m' not in data:
        raise ValueError(f'{source}: the bag names program {data.get("program")} but not '
                         'the work offset it ran with (custom_data work_offset_m)')
    if 'program_text' not in data:
        raise ValueError(f'{source}: the bag names program {data.get("program")} but holds '
                         f'no text of it ({data.get("program_text_missing", "not recorded")})')
    from ..nc.interpreter import parse_program
    from ..nc.run import machine_interpreter_config

    machine = MachineParams.from_mapping(json.loads(data['machine']), source=source)
    offset = tuple(float(x) for x in json.loads(data['work_offset_m']))
    config = machine_interpreter_config(machine, offset, machine.kinematics)
    program = parse_program(data['program_text'], config, data.get('program', '<bag>'))
    return BagProgram(program, machine, offset)  # type: ignore[arg-type]


def sample_lines(status: Sequence[tuple[int, int]], time_s: np.ndarray) -> np.ndarray:
    """The program line at each sample time [s]: that of the newest of ``status`` ((stamp
    [ns], line) in stamp order, :attr:`.series.RunData.status`) at or before it (0 before
    the first)."""
    lines = np.zeros(len(time_s), dtype=int)
    if status:
        stamps = np.array([s for s, _ in status], dtype=np.int64)
        values = np.array([v for _, v in status])
        sample_ns = np.round(np.asarray(time_s) * 1e9).astype(np.int64)
        index = np.searchsorted(stamps, sample_ns, side='right') - 1
        lines = np.where(index >= 0, values[np.maximum(index, 0)], 0)
    return lines


def read_status(bag: Path) -> list[tuple[int, int]]:
    """Every nc/status of ``bag`` as (stamp [ns], line), in stamp order.

    Raises:
        BagError: the bag cannot be read or has no nc/status; ValueError: a status has no
            line.
    """
    return sorted(status_line(m) for _, m in read_messages(bag, 'nc/status'))
