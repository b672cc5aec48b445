"""RS-274/NGC text -> canonical moves, as LinuxCNC reads it; reading stops at M2/M30.

A block runs in phases, in LinuxCNC's order of execution: its words are sorted and their
use checked (:mod:`.words`), then each step runs against the modal state
(:mod:`.modal`), the motion last but the stop (:mod:`.motion`).
"""

from __future__ import annotations

import math
from pathlib import Path

from .codes import G, GGroup, M, MGroup
from .config import DEFAULT_CONFIG, INCH_M, MM_M, InterpreterConfig
from .lexer import ProgramError, Word, lex_line
from .modal import ModalState
from .motion import motion_block
from .moves import Dwell, PathMode, Program, SpindleChange, ToolChange
from .words import Block, check_words, g_name, read_block

__all__ = ['load_program', 'parse_program']

_RPM_RAD_S = 2.0 * math.pi / 60.0
_SPINDLE: dict[int, str] = {M.M_3: 'cw', M.M_4: 'ccw', M.M_5: 'off'}


class _Interpreter(ModalState):
    """Reads a program block by block into the modal state's moves."""

    def run(self, text: str) -> Program:
        """Reads the whole program; the first error raises."""
        lines = text.split('\n')
        if lines[0].startswith('\ufeff'):
            lines[0] = lines[0][1:]
        opened = False
        seen = False  # a non-blank line has been read
        blocks_seen = False
        last_content = 1
        end_line = 0
        for number, raw in enumerate(lines, 1):
            if raw.endswith('\r'):
                raw = raw[:-1]
            stripped = raw.strip()
            if not stripped:
                continue
            last_content = number
            if stripped == '%':
                if not seen:
                    seen = opened = True
                    continue
                if not opened:
                    raise ProgramError(self.file, number, raw.index('%') + 1, '',
                                       "a '%' line closes a program only if one opens it")
                if not blocks_seen:
                    raise ProgramError(self.file, number, 1, '', 'empty program')
                end_line = number
                break
            seen = blocks_seen = True
            self.line = number
            self.raw = raw
            lexed = lex_line(raw, self.file, number)
            if lexed.block_delete:  # the block delete switch is on: lexed, not run
                self.stats['deleted_blocks'] += 1
                continue
            self.stats['blocks'] += 1
            self.stats['comments'] += lexed.comments
            if self.block(lexed.words):
                end_line = number
                break
        else:
            if not blocks_seen:
                raise ProgramError(self.file, 1, 1, '', 'empty program')
            reason = 'program has no M2/M30' + (" and no closing '%'" if opened else '')
            raise ProgramError(self.file, last_content, 1, '', reason)
        self.stats['lines'] = end_line
        self.stats['moves'] = len(self.moves)
        start_tilt = self.config.start_tilt_rad
        return Program(self.file, text, tuple(self.moves), self.config.start_m,
                       self.config.work_offset_m, end_line, dict(self.stats),
                       (float(start_tilt[0]), float(start_tilt[1])))

    def block(self, words: tuple[Word, ...]) -> bool:
        """Runs one block in LinuxCNC's order of execution; True at M2/M30."""
        return self.execute(read_block(self, words))

    def execute(self, block: Block) -> bool:
        """Checks the words' use, then runs them in order; True at M2/M30."""
        move = check_words(self, block)
        inverse_f = self.feed_rate(block)
        self.spindle_and_tool(block)
        self.dwell(block)
        self.plane_and_units(block)
        self.tool_length(block)
        self.path_and_distance(block)
        self.motion_phase(block, move, inverse_f)
        return self.stop(block)

    def feed_rate(self, block: Block) -> float | None:
        """Steps 2 and 3: the feed rate mode and the feed rate; the inverse time F, if any."""
        gcodes, args = block.gcodes, block.args
        # 2. feed rate mode; leaving G93 leaves no feed rate in force (F needed again).
        entry = gcodes.get(GGroup.FEED_RATE_MODE)
        if entry is not None:
            inverse = entry[0] == G.G_93
            if self.inverse_time and not inverse:
                self.feed_m_s = None
                self.feed_number = None
            self.inverse_time = inverse
        # 3. feed rate, in the units in force before this block's G20/G21 (step 12).
        f_word = args.get('F')
        inverse_f: float | None = None
        if f_word is not None:
            if f_word.value <= 0.0:
                raise self.fail(f_word, 'the feed rate must be > 0')
            if self.inverse_time:
                inverse_f = f_word.value
            else:
                self.feed_m_s = f_word.value * self.unit_m / 60.0
                self.feed_number = f_word.value
        return inverse_f

    def spindle_and_tool(self, block: Block) -> None:
        """Steps 4 to 7: spindle speed, tool selection, tool change, spindle on/off."""
        mcodes, args, source = block.mcodes, block.args, block.source
        # 4. spindle speed; 7. spindle on/off.
        s_word = args.get('S')
        if s_word is not None:
            if s_word.value < 0.0:
                raise self.fail(s_word, 'the spindle speed must be >= 0')
            self.speed_rad_s = s_word.value * _RPM_RAD_S
        # 5. select tool; 6. change tool.
        t_word = args.get('T')
        if t_word is not None:
            self.selected = self.tool_number(t_word)
        entry = mcodes.get(MGroup.TOOL_CHANGE)
        if entry is not None:
            self.change_tool(entry[1], source)
        entry = mcodes.get(MGroup.SPINDLE)
        if entry is not None:
            self.direction = _SPINDLE[entry[0]]
        if s_word is not None or entry is not None:
            self.moves.append(SpindleChange(self.direction, self.speed_rad_s, source))

    def dwell(self, block: Block) -> None:
        """Step 10: G4 P, the dwell time [s]."""
        p_word = block.args.get('P')
        entry = block.gcodes.get(GGroup.NON_MODAL)
        if entry is not None:
            if p_word is None:
                raise self.fail(entry[1], 'G4 needs a P word: the dwell time [s]')
            if p_word.value < 0.0:
                raise self.fail(p_word, 'the dwell time must be >= 0')
            self.moves.append(Dwell(self.base, p_word.value, block.source))

    def plane_and_units(self, block: Block) -> None:
        """Steps 11 and 12 (13, G40: nothing to cancel)."""
        gcodes = block.gcodes
        entry = gcodes.get(GGroup.PLANE)
        if entry is not None:
            self.plane = entry[0]
        entry = gcodes.get(GGroup.UNITS)
        if entry is not None:
            self.unit_m = INCH_M if entry[0] == G.G_20 else MM_M

    def tool_length(self, block: Block) -> None:
        """Step 14: the tool length offset (G43/G49)."""
        tool_entry = block.gcodes.get(GGroup.TOOL_LENGTH_OFFSET)
        h_word = block.args.get('H')
        # 14. tool length offset: the tip stays where it is, the program position moves.
        if tool_entry is not None:
            if tool_entry[0] == G.G_43:
                tool, offset_m = self.tool_from_table(tool_entry[1], h_word)
            else:
                tool, offset_m = 0, 0.0
            self.position[2] += self.tool_offset_m - offset_m
            self.tool, self.tool_offset_m = tool, offset_m
            self.moves.append(ToolChange(tool, offset_m, block.source))

    def path_and_distance(self, block: Block) -> None:
        """Steps 16 and 17: path control and the distance modes."""
        gcodes, p_word = block.gcodes, block.args.get('P')
        path_entry = gcodes.get(GGroup.PATH_CONTROL)
        g64 = path_entry is not None and path_entry[0] == G.G_64
        # 16. path control (G64 P in this block's units); 17. distance modes.
        if path_entry is not None:
            if g64:
                tolerance_m = self.config.tolerance_m
                if p_word is not None:
                    if p_word.value < 0.0:
                        raise self.fail(p_word, 'the G64 tolerance must be >= 0')
                    tolerance_m = p_word.value * self.unit_m
                self.path = PathMode('G64', tolerance_m)
            else:
                self.path = PathMode(g_name(path_entry[0]), 0.0)
        entry = gcodes.get(GGroup.DISTANCE_MODE)
        if entry is not None:
            self.incremental = entry[0] == G.G_91
        entry = gcodes.get(GGroup.ARC_DISTANCE_MODE)
        if entry is not None:
            self.arc_incremental = entry[0] == G.G_91_1

    def motion_phase(self, block: Block, move: int | None, inverse_f: float | None) -> None:
        """Step 20: the motion mode, and the block's motion."""
        motion = block.gcodes.get(GGroup.MOTION)
        motion_word: Word | None = motion[1] if motion else None
        axis = block.axis
        if motion is not None:
            self.motion = None if motion[0] == G.G_80 else motion[0]
        if move is not None:
            motion_block(self, move, motion_word or axis[0], axis, block.args, inverse_f,
                         block.source)

    def stop(self, block: Block) -> bool:
        """Step 21: M2/M30 ends the program (True); the spindle stops with it."""
        entry = block.mcodes.get(MGroup.STOPPING)
        if entry is not None:
            if self.direction != 'off':
                self.direction = 'off'
                self.moves.append(SpindleChange('off', self.speed_rad_s, block.source))
            return True
        return False


def parse_program(text: str, config: InterpreterConfig = DEFAULT_CONFIG,
                  file: str = '<string>') -> Program:
    """Reads an RS-274/NGC program into canonical moves (base_link, m, m/s, rad, s).

    LinuxCNC's semantics and order of execution within a block. The program ends at the
    first M2/M30 (lines after it are not read, as LinuxCNC does) or, for a program opened
    by a '%' line, at the closing '%' line; without either it is an error. Block delete is
    on: a block starting with '/' is checked for syntax only and skipped. Columns count
    characters (a tab is one).

    With ``config.axes`` holding A and B (tcp kinematics) A/B words are the tool's tilts
    alpha (about X) and beta (about Y) in degrees, absolute under G90, incremental under
    G91, modal; beyond ``config.tilt_max_rad`` they are errors at their word. In G2/G3
    they are interpolated linearly along the arc (the planner's choice for every move).
    A block with only A/B words is a pure rotary move: its G94 feed is the F number in
    degrees per minute (LinuxCNC), stored as ``StraightFeed.feed_rad_s``. A tilt change
    while a G43 offset is in force is an error (the offset is along Z).

    Args:
        text: The program.
        config: The machine: start point, G54 offset, tool table, G64 tolerance, axes.
        file: The name errors and sources give.

    Returns:
        The checked program, every move with its source line.

    Raises:
        ProgramError: The first error in the program (nothing is returned then).
    """
    return _Interpreter(config, file).run(text)


def load_program(path: str | Path, config: InterpreterConfig = DEFAULT_CONFIG) -> Program:
    """Reads an RS-274/NGC program file (UTF-8) into canonical moves; see parse_program.

    Args:
        path: The program file; its name is the file errors and sources give.
        config: The machine.

    Returns:
        The checked program.

    Raises:
        ProgramError: The file cannot be read (line 0) or the program has an error.
    """
    name = str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise ProgramError(name, 0, 0, '', f'cannot read the program: {err.strerror or err}') \
            from err
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ProgramError(name, 0, 0, '', f'not UTF-8 text (byte {err.start})') from err
    return parse_program(text, config, name)
