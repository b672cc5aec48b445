"""Words: a block's words sorted into codes by modal group and arguments by letter, and
the checks of their use (each word must be used, by one code), before any runs."""

from __future__ import annotations

from dataclasses import dataclass

from .codes import G, GGroup, M, MGroup
from .config import MACHINE_AXES
from .lexer import Word
from .modal import ModalState
from .motion import ARCS
from .moves import Source

__all__ = ['Block', 'check_words', 'g_name', 'read_block']

#: The modal group of each supported G code.
_G_GROUP: dict[int, int] = {
    G.G_0: GGroup.MOTION, G.G_1: GGroup.MOTION, G.G_2: GGroup.MOTION, G.G_3: GGroup.MOTION,
    G.G_80: GGroup.MOTION,
    G.G_4: GGroup.NON_MODAL,  # dwell
    G.G_17: GGroup.PLANE, G.G_18: GGroup.PLANE, G.G_19: GGroup.PLANE,
    G.G_20: GGroup.UNITS, G.G_21: GGroup.UNITS,
    G.G_40: GGroup.CUTTER_COMPENSATION,  # off: the only state there is
    G.G_43: GGroup.TOOL_LENGTH_OFFSET, G.G_49: GGroup.TOOL_LENGTH_OFFSET,
    G.G_54: GGroup.COORDINATE_SYSTEM,
    G.G_61: GGroup.PATH_CONTROL, G.G_61_1: GGroup.PATH_CONTROL, G.G_64: GGroup.PATH_CONTROL,
    G.G_90: GGroup.DISTANCE_MODE, G.G_91: GGroup.DISTANCE_MODE,
    G.G_90_1: GGroup.ARC_DISTANCE_MODE, G.G_91_1: GGroup.ARC_DISTANCE_MODE,
    G.G_93: GGroup.FEED_RATE_MODE, G.G_94: GGroup.FEED_RATE_MODE,
}
_G_GROUP_NAMES: dict[int, str] = {
    GGroup.NON_MODAL: 'non-modal', GGroup.MOTION: 'motion', GGroup.PLANE: 'plane',
    GGroup.DISTANCE_MODE: 'distance mode', GGroup.ARC_DISTANCE_MODE: 'arc distance mode',
    GGroup.FEED_RATE_MODE: 'feed rate mode', GGroup.UNITS: 'units',
    GGroup.CUTTER_COMPENSATION: 'cutter radius compensation',
    GGroup.TOOL_LENGTH_OFFSET: 'tool length offset',
    GGroup.COORDINATE_SYSTEM: 'coordinate system', GGroup.PATH_CONTROL: 'path control',
}
#: The modal group of each supported M code.
_M_GROUP: dict[int, int] = {
    M.M_2: MGroup.STOPPING, M.M_30: MGroup.STOPPING, M.M_6: MGroup.TOOL_CHANGE,
    M.M_3: MGroup.SPINDLE, M.M_4: MGroup.SPINDLE, M.M_5: MGroup.SPINDLE,
}
_M_GROUP_NAMES: dict[int, str] = {MGroup.STOPPING: 'stopping',
                                  MGroup.TOOL_CHANGE: 'tool change', MGroup.SPINDLE: 'spindle'}


@dataclass(frozen=True)
class Block:
    """One block's words: its G and M codes by modal group (code, word), its other words
    by letter, and its source line."""

    gcodes: dict[int, tuple[int, Word]]
    mcodes: dict[int, tuple[int, Word]]
    args: dict[str, Word]
    source: Source

    @property
    def axis(self) -> list[Word]:
        """The axis words, in the order X Y Z A B."""
        return [self.args[letter] for letter in 'XYZAB' if letter in self.args]


def g_name(code: int) -> str:
    return f'G{code // 10}.{code % 10}' if code % 10 else f'G{code // 10}'


def _g_unsupported(code: int) -> str:
    if 550 <= code <= 593:
        return 'unsupported: only the G54 work coordinate system is supported'
    if code in (410, 411, 420, 421):
        return 'unsupported: cutter radius compensation'
    if code in (431, 432):
        return 'unsupported: only G43 H (tool table offsets) is supported'
    if code in (100, 280, 281, 300, 301, 530, 920, 921, 922, 923):
        return 'unsupported: no G10/G28/G30/G53/G92 coordinate changes'
    if 730 <= code <= 890:
        return 'unsupported: canned cycles'
    return 'unsupported G code'


def _m_unsupported(code: int) -> str:
    if code in (98, 99):
        return 'unsupported: subroutines'
    if code in (0, 1, 60):
        return 'unsupported: program stops (M0/M1/M60)'
    if code in (7, 8, 9):
        return 'unsupported: this machine has no coolant'
    return 'unsupported M code'


def _letter_unsupported(letter: str) -> str:
    if letter == 'D':
        return 'unsupported: cutter radius compensation (D)'
    if letter in 'LQ':
        return f'unsupported: {letter} words (canned cycles, G10)'
    return f'{letter} is not an RS-274/NGC word'


def read_block(state: ModalState, words: tuple[Word, ...]) -> Block:
    """Sorts a block's words; a bad, unsupported or repeated word is an error."""
    gcodes: dict[int, tuple[int, Word]] = {}
    mcodes: dict[int, tuple[int, Word]] = {}
    args: dict[str, Word] = {}
    number: int | None = None
    for index, word in enumerate(words):
        letter = word.letter
        if letter == 'G':
            code = round(word.value * 10.0)
            if abs(word.value * 10.0 - code) > 1e-6:
                raise state.fail(word, 'bad G code (at most one decimal)')
            group = _G_GROUP.get(code)
            if group is None:
                raise state.fail(word, _g_unsupported(code))
            state.claim(gcodes, group, code, word, _G_GROUP_NAMES)
        elif letter == 'M':
            code = round(word.value)
            if code != word.value:
                raise state.fail(word, 'bad M code (not an integer)')
            group = _M_GROUP.get(code, -1)
            if group < 0:
                raise state.fail(word, _m_unsupported(code))
            state.claim(mcodes, group, code, word, _M_GROUP_NAMES)
        elif letter == 'N':
            if index:
                raise state.fail(word, 'the N word must begin the block')
            if word.value < 0 or word.value != int(word.value):
                raise state.fail(word, 'a line number is a non-negative integer')
            number = int(word.value)
        else:
            if letter in MACHINE_AXES and (letter not in 'XYZAB'
                                            or letter not in state.config.axes):
                if letter not in state.config.axes:
                    raise state.fail(word, f'this machine has no {letter} axis '
                                           f'(axes {state.config.axes})')
                raise state.fail(word, f"{letter} moves are not supported by this machine's "
                                       'kinematics')
            if letter not in 'ABFHIJKPRSTXYZ':
                raise state.fail(word, _letter_unsupported(letter))
            if letter in args:
                raise state.fail(word, f'a second {letter} word in the block')
            args[letter] = word
    return Block(gcodes, mcodes, args, Source(state.file, state.line, state.raw, number))


def check_words(state: ModalState, block: Block) -> int | None:
    """Checks the words' use: axis words need a motion mode (not G80), I/J/K/R an arc, P
    one user (G4, G2/G3 or G64), H a G43. Returns the motion the block makes (G0, G1,
    G2, G3), None: none."""
    gcodes, args, axis = block.gcodes, block.args, block.axis
    motion = gcodes.get(GGroup.MOTION)
    move: int | None = None  # the motion the block makes
    if motion is not None:
        if motion[0] == G.G_80:
            if axis:
                raise state.fail(axis[0], f'{axis[0].letter} word with G80 (no motion mode)')
        elif axis or motion[0] in ARCS:
            move = motion[0]
    elif axis:
        if state.motion is None:
            raise state.fail(axis[0], f'{axis[0].letter} word with no motion mode in force '
                                      '(G0, G1, G2 or G3)')
        move = state.motion
    is_arc = move in ARCS
    if not is_arc:
        for letter in 'IJKR':
            if letter in args:
                raise state.fail(args[letter], f'{letter} word with no G2 or G3 to use it')
    p_word = args.get('P')
    path_entry = gcodes.get(GGroup.PATH_CONTROL)
    g64 = path_entry is not None and path_entry[0] == G.G_64
    if p_word is not None:
        users = [name for name, uses in (('G4', GGroup.NON_MODAL in gcodes), ('G2/G3', is_arc),
                                                ('G64', g64))
                 if uses]
        if not users:
            raise state.fail(p_word, 'P word with no G4, G2/G3 or G64 to use it')
        if len(users) > 1:
            raise state.fail(p_word, f'P word wanted by both {users[0]} and {users[1]}')
    h_word = args.get('H')
    tool_entry = gcodes.get(GGroup.TOOL_LENGTH_OFFSET)
    if h_word is not None and (tool_entry is None or tool_entry[0] != G.G_43):
        raise state.fail(h_word, 'H word with no G43 to use it')
    return move
