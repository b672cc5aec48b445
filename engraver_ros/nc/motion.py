"""Motion: a block's G0, G1, G2 or G3 to its axis words, as canonical moves."""

from __future__ import annotations

import math

from .codes import G
from .config import ARC_RADIUS_TOLERANCE_MM, DEG_RAD, MM_M, ZERO_LENGTH_M
from .lexer import Word
from .modal import ModalState
from .moves import ArcFeed, Source, StraightFeed, Traverse

__all__ = ['ARCS', 'motion_block']

_TWO_PI = 2.0 * math.pi
_AXIS_INDEX = {'X': 0, 'Y': 1, 'Z': 2}
_TILT_INDEX = {'A': 0, 'B': 1}
# Plane -> (first, second, normal) axis indices, right-handed: first x second = normal.
_PLANES: dict[int, tuple[int, int, int]] = {G.G_17: (0, 1, 2), G.G_18: (2, 0, 1), G.G_19: (1, 2, 0)}
_PLANE_NAMES: dict[int, str] = {G.G_17: 'XY', G.G_18: 'XZ', G.G_19: 'YZ'}
ARCS = (G.G_2, G.G_3)


def motion_block(state: ModalState, move: int, word: Word, axis: list[Word], args: dict[str, Word],
                 inverse_f: float | None, source: Source) -> None:
    """G0, G1, G2 or G3 to the block's axis words."""
    target = list(state.position)
    tilt = list(state.tilt)
    for axis_word in axis:
        if axis_word.letter in _TILT_INDEX:
            index = _TILT_INDEX[axis_word.letter]
            value_rad = axis_word.value * DEG_RAD  # rotary words are in degrees
            tilt[index] = tilt[index] + value_rad if state.incremental else value_rad
            state.check_tilt(axis_word, tilt[index])
            continue
        index = _AXIS_INDEX[axis_word.letter]
        value_m = axis_word.value * state.unit_m
        target[index] = target[index] + value_m if state.incremental else value_m
    if axis:
        state.stats['motion_blocks'] += 1
    tilt0 = (state.tilt[0], state.tilt[1])
    tilt1 = (tilt[0], tilt[1])
    if tilt1 != tilt0 and state.tool_offset_m != 0.0:
        raise state.fail(word, 'a tilted tool with a tool length offset (G43) is not '
                               'supported: the offset is along Z (cancel it with G49)')
    feed_m_s, duration_s = (None, None) if move == G.G_0 else state.feed(word, inverse_f)
    if move in ARCS:
        _arc(state, move, word, axis, args, target, feed_m_s, duration_s, source, tilt1)
        state.position = target
        state.tilt = tilt
        return
    end = state.to_base(target)
    state.position = target
    state.tilt = tilt
    rotary = math.dist(end, state.base) <= ZERO_LENGTH_M
    if rotary and tilt1 == tilt0:
        state.stats['zero_length_moves'] += 1
        return
    if rotary:
        end = state.base  # a pure rotary move: the tip stays exactly where it is
    if move == G.G_0:
        state.moves.append(Traverse(state.base, end, state.path, source, tilt0, tilt1))
    elif rotary and feed_m_s is not None:
        # LinuxCNC: a move of rotary axes alone takes F in degrees per minute
        assert state.feed_number is not None
        state.moves.append(StraightFeed(state.base, end, None, None, state.path, source,
                                        tilt0, tilt1,
                                        feed_rad_s=state.feed_number * DEG_RAD / 60.0))
    else:
        state.moves.append(StraightFeed(state.base, end, feed_m_s, duration_s, state.path,
                                        source, tilt0, tilt1))
    state.base = end


def _arc(state: ModalState, move: int, word: Word, axis: list[Word], args: dict[str, Word],
         target: list[float], feed_m_s: float | None, duration_s: float | None,
         source: Source, tilt1: tuple[float, float]) -> None:
    """G2/G3 from the current position to ``target`` (program position [m])."""
    first, second, normal_axis = _PLANES[state.plane]
    plane = _PLANE_NAMES[state.plane]
    name = 'G2' if move == G.G_2 else 'G3'
    clockwise = move == G.G_2
    letters = 'XYZ'[first] + 'XYZ'[second]
    if not any(w.letter in letters for w in axis):
        raise state.fail(word, f'{name} in the {plane} plane needs an {letters[0]} '
                               f'or {letters[1]} word')
    offsets = 'IJK'[first] + 'IJK'[second]
    wrong = 'IJK'[normal_axis]
    if wrong in args:
        raise state.fail(args[wrong], f'{wrong} word with an arc in the {plane} plane '
                                      f'(its centre takes {offsets[0]} and {offsets[1]})')
    start = state.position
    r_word = args.get('R')
    given = [args[letter] for letter in offsets if letter in args]
    if r_word is not None:
        if given:
            raise state.fail(r_word, 'an arc takes R or I/J/K, not both')
        centre = _r_centre(state, r_word, clockwise, first, second, target)
    elif given:
        if not state.arc_incremental and len(given) < 2:
            raise state.fail(word, f'G90.1 (absolute arc centre) needs both {offsets[0]} '
                                   f'and {offsets[1]}')
        centre = list(start)
        for offset_word in given:
            index = 'IJK'.index(offset_word.letter)
            value_m = offset_word.value * state.unit_m
            centre[index] = start[index] + value_m if state.arc_incremental else value_m
    else:
        raise state.fail(word, f'{name} needs a centre: {offsets[0]}/{offsets[1]} or R')
    centre[normal_axis] = start[normal_axis]
    sa, sb = start[first] - centre[first], start[second] - centre[second]
    ea, eb = target[first] - centre[first], target[second] - centre[second]
    radius_m = math.hypot(sa, sb)
    if radius_m <= ZERO_LENGTH_M:
        raise state.fail(word, 'zero radius: the centre is the start point')
    end_radius_m = math.hypot(ea, eb)
    if abs(end_radius_m - radius_m) / MM_M > ARC_RADIUS_TOLERANCE_MM:
        raise state.fail(word, f'radius to the end ({end_radius_m / MM_M:.4f} mm) differs '
                               f'from radius to the start ({radius_m / MM_M:.4f} mm) by more '
                               f'than {ARC_RADIUS_TOLERANCE_MM} mm')
    chord_m = math.hypot(target[first] - start[first], target[second] - start[second])
    if chord_m <= ZERO_LENGTH_M:
        angle_rad = _TWO_PI
    else:
        cross = sa * eb - sb * ea
        angle_rad = math.atan2(-cross if clockwise else cross, sa * ea + sb * eb)
        if angle_rad <= 0.0:
            angle_rad += _TWO_PI
    p_word = args.get('P')
    if p_word is not None:
        turns = int(p_word.value)
        if turns != p_word.value or turns < 1:
            raise state.fail(p_word, 'the number of turns P must be a positive integer')
        angle_rad += _TWO_PI * (turns - 1)
    normal = [0.0, 0.0, 0.0]
    normal[normal_axis] = -1.0 if clockwise else 1.0
    centre_m = list(state.to_base(centre))
    centre_m[normal_axis] = state.base[normal_axis]  # exactly in the start's plane
    end = state.to_base(target)
    state.moves.append(ArcFeed(state.base, end, (centre_m[0], centre_m[1], centre_m[2]),
                               (normal[0], normal[1], normal[2]), angle_rad, radius_m,
                               feed_m_s, duration_s, state.path, source,
                               (state.tilt[0], state.tilt[1]), tilt1))
    state.base = end


def _r_centre(state: ModalState, r_word: Word, clockwise: bool, first: int, second: int,
              target: list[float]) -> list[float]:
    """An R arc's centre (program position [m]), LinuxCNC's: R > 0 the arc <= 180 deg."""
    start = state.position
    radius_m = abs(r_word.value) * state.unit_m
    if radius_m <= ZERO_LENGTH_M:
        raise state.fail(r_word, 'zero radius')
    da, db = target[first] - start[first], target[second] - start[second]
    chord_m = math.hypot(da, db)
    if chord_m <= ZERO_LENGTH_M:
        raise state.fail(r_word, 'an R arc cannot be a full circle (the end is the start): '
                                 'use I/J/K')
    if (chord_m - 2.0 * radius_m) / MM_M > ARC_RADIUS_TOLERANCE_MM:
        raise state.fail(r_word, f'radius too small to reach the end: the chord is '
                                 f'{chord_m / MM_M:.4f} mm, '
                                 f'2|R| {2.0 * radius_m / MM_M:.4f} mm')
    half_m = 0.5 * chord_m
    rise_m = math.sqrt(max(radius_m * radius_m - half_m * half_m, 0.0))
    # The centre to the left of the chord (seen along the plane's normal) for a
    # counterclockwise arc of R > 0 and for a clockwise one of R < 0.
    side = 1.0 if (not clockwise) == (r_word.value > 0.0) else -1.0
    centre = list(start)
    centre[first] = start[first] + 0.5 * da - side * rise_m * db / chord_m
    centre[second] = start[second] + 0.5 * db + side * rise_m * da / chord_m
    return centre
