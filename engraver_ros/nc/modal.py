"""ModalState: what is in force while a program is read (LinuxCNC's modal groups), the
moves so far, and the look-ups a block makes in it (tool table, feed, tilt limit)."""

from __future__ import annotations

from .codes import G
from .config import DEG_RAD, MM_M, InterpreterConfig, Vec3
from .lexer import ProgramError, Word
from .moves import Move, PathMode, Source, ToolLoad

__all__ = ['ModalState']


class ModalState:
    """The modal state while a program is read, and the moves so far."""

    def __init__(self, config: InterpreterConfig, file: str) -> None:
        self.config = config
        self.file = file
        self.line = 0
        self.raw = ''
        self.moves: list[Move] = []
        self.stats = {'lines': 0, 'blocks': 0, 'motion_blocks': 0, 'comments': 0,
                      'deleted_blocks': 0, 'zero_length_moves': 0, 'moves': 0}
        # Modal state: G17 G21 G90 G91.1 G94 G54 G49 G64, no motion mode, spindle off.
        self.motion: int | None = None
        self.plane: int = G.G_17
        self.unit_m = MM_M
        self.incremental = False
        self.arc_incremental = True
        self.inverse_time = False
        self.feed_m_s: float | None = None
        self.feed_number: float | None = None  # the F word's number in force (G94)
        self.direction = 'off'
        self.speed_rad_s = 0.0
        self.tool = 0  # the tool whose length offset is in force (G43)
        self.tool_offset_m = 0.0
        self.selected: int | None = None  # T: the tool the next M6 loads
        self.loaded = 0  # M6: the tool in the spindle (0: none)
        self.path = PathMode('G64', config.tolerance_m)
        work = config.work_offset_m
        self.base: Vec3 = config.start_m
        # The program position [m]: base_link = position + work offset + (0, 0, tool offset).
        self.position = [s - w for s, w in zip(config.start_m, work, strict=True)]
        # The tool's tilts (alpha, beta) = (A, B) [rad]; program and machine agree.
        self.tilt = [float(config.start_tilt_rad[0]), float(config.start_tilt_rad[1])]

    def fail(self, word: Word, reason: str) -> ProgramError:
        """An error at ``word`` of the current line."""
        return ProgramError(self.file, self.line, word.column, word.text, reason)

    def claim(self, codes: dict[int, tuple[int, Word]], group: int, code: int, word: Word,
              names: dict[int, str]) -> None:
        """Give ``group`` of this block to ``code``; a second code of the group is an error."""
        if group in codes:
            raise self.fail(word, f'{codes[group][1].text} and {word.text} are both in modal '
                                  f'group {group} ({names[group]})')
        codes[group] = (code, word)

    def to_base(self, position: list[float]) -> Vec3:
        work = self.config.work_offset_m
        return (position[0] + work[0], position[1] + work[1],
                position[2] + work[2] + self.tool_offset_m)

    def tool_table(self) -> dict[int, float]:
        """Each tool's length offset by its number [m]."""
        offsets = self.config.tool_offsets_m
        numbers = self.config.tool_numbers or tuple(range(1, len(offsets) + 1))
        return dict(zip(numbers, offsets, strict=True))

    def tool_number(self, t_word: Word) -> int:
        """T n: a tool of the table, or 0 (none)."""
        table = self.tool_table()
        tool = int(t_word.value)
        if tool != t_word.value or (tool != 0 and tool not in table):
            tools = ', '.join(str(n) for n in sorted(table)) or 'none: the table is empty'
            raise self.fail(t_word, f'not in the tool table (tools {tools}; T0: none)')
        return tool

    def change_tool(self, m6: Word, source: Source) -> None:
        """M6: the selected tool goes into the spindle, which must be stopped."""
        if self.selected is None:
            raise self.fail(m6, 'M6 with no tool selected: a T word before it or in its '
                                'block names the tool')
        if self.direction != 'off':
            raise self.fail(m6, 'M6 with the spindle turning: stop it (M5) before the tool '
                                'change')
        self.loaded = self.selected
        self.moves.append(ToolLoad(self.loaded, source))

    def tool_from_table(self, g43: Word, h_word: Word | None) -> tuple[int, float]:
        """G43 H n: the tool number and its length offset [m]; G43 alone: the loaded
        tool's (M6)."""
        table = self.tool_table()
        if h_word is None:
            if self.loaded == 0:
                raise self.fail(g43, 'G43 with no H word uses the loaded tool\'s offset, and '
                                     'no tool is loaded (T n M6)')
            return self.loaded, table[self.loaded]
        tool = int(h_word.value)
        if tool != h_word.value or tool not in table:
            entries = (', '.join(f'H{n}' for n in sorted(table)) if table
                       else 'none: the tool table is empty')
            raise self.fail(h_word, f'not in the tool table (entries {entries})')
        return tool, table[tool]

    def feed(self, word: Word, inverse_f: float | None) -> tuple[float | None, float | None]:
        """(feed [m/s], duration [s]) of a feed move: one of them set."""
        if self.inverse_time:
            if inverse_f is None:
                raise self.fail(word, 'G93 (inverse time) needs an F word on every feed block')
            return None, 60.0 / inverse_f
        if self.feed_m_s is None:
            raise self.fail(word, 'no feed rate in force: program F before a G1, G2 or G3')
        return self.feed_m_s, None

    def check_tilt(self, word: Word, value_rad: float) -> None:
        """A tilt beyond the machine's limit is an error at its word."""
        limit = self.config.tilt_max_rad
        if limit is not None and abs(value_rad) > limit + 1e-12:
            name = 'alpha' if word.letter == 'A' else 'beta'
            raise self.fail(word, f'{word.letter} {value_rad / DEG_RAD:.6g} deg ({name} '
                                  f'{value_rad:.6g} rad) is beyond the machine\'s tilt limit '
                                  f'+-{limit / DEG_RAD:.6g} deg (tilt_max_rad {limit:g})')
