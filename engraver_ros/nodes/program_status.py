"""The program's nc/status as the plant reads it: the run's end so far and each step's line."""

from __future__ import annotations

import bisect
from typing import Any

from ..contract import BadMessage, stamp_ns

__all__ = ['ProgramLines', 'read_nc_status']


def read_nc_status(msg: Any) -> tuple[int, int | None, int]:
    """An nc/status's stamp [ns], the run's last step it gives (None: not known yet) and
    its program line.

    Raises:
        BadMessage: a value is missing or not a number (undecodable).
    """
    try:
        values = {kv.key: kv.value for kv in msg.status[0].values}
        end = values['end_step']
        return (stamp_ns(msg.header.stamp), None if end == 'none' else int(end),
                int(values['line']))
    except (IndexError, KeyError, ValueError) as err:
        raise BadMessage(f'nc/status: {err!r}', 'undecodable') from err


class ProgramLines:
    """The program line of every step: the step each new line's first status came at."""

    def __init__(self) -> None:
        self.steps: list[int] = []
        self.lines: list[int] = []

    def add(self, step: int, line: int) -> None:
        """Take the status of ``step``: a new line starts there (the same line adds nothing)."""
        if not self.steps or self.lines[-1] != line:
            self.steps.append(step)
            self.lines.append(line)

    def at(self, k: int) -> int:
        """The program line at step ``k``: the newest status's at or before it (0: none)."""
        i = bisect.bisect_right(self.steps, k)
        return self.lines[i - 1] if i else 0
