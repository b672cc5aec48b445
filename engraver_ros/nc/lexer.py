"""RS-274/NGC lines -> words: comments, block delete, whitespace and number syntax."""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ['LexedLine', 'ProgramError', 'Word', 'lex_line']


class ProgramError(ValueError):
    """An NC program that cannot be run: where (file, 1-based line and column), which word, why.

    ``str(err)`` is ``'{file}:{line}:{column}: {word}: {reason}'`` (without ``'{word}: '``
    when the error is not about one word).
    """

    def __init__(self, file: str, line: int, column: int, word: str, reason: str) -> None:
        self.file = file
        self.line = line
        self.column = column
        self.word = word
        self.reason = reason
        super().__init__(self._message())

    def _message(self) -> str:
        where = f'{self.file}:{self.line}:{self.column}: '
        return f'{where}{self.word}: {self.reason}' if self.word else where + self.reason

    def __str__(self) -> str:
        return self._message()

    def __reduce__(self) -> tuple[type[ProgramError], tuple[str, int, int, str, str]]:
        return type(self), (self.file, self.line, self.column, self.word, self.reason)


@dataclass(frozen=True, slots=True)
class Word:
    """One word of a block: a letter and its number."""

    letter: str
    """Upper case, 'A'..'Z'."""
    value: float
    text: str
    """As written, upper case, without whitespace (e.g. 'G01', 'X-.5')."""
    column: int
    """1-based column of the letter in the line."""


@dataclass(frozen=True, slots=True)
class LexedLine:
    """A line split into its words (comments removed)."""

    words: tuple[Word, ...]
    comments: int
    """How many comments, ``( ... )`` and ``;``, the line holds."""
    block_delete: bool
    """The line starts with '/'."""


# A letter and a number: optional sign, digits with an optional point, or a point and digits.
_WORD_RE = re.compile(r'([A-Z])([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+))')
_COMMENT_START_RE = re.compile(r'[(;]')


def _error(file: str, line: int, column: int, word: str, reason: str) -> ProgramError:
    return ProgramError(file, line, column, word, reason)


def _segments(raw: str, file: str, line: int) -> tuple[list[tuple[int, str]], int]:
    """The line's code pieces (offset, text) between comments, and the number of comments."""
    segments: list[tuple[int, str]] = []
    comments = 0
    pos = 0
    while True:
        match = _COMMENT_START_RE.search(raw, pos)
        if match is None:
            segments.append((pos, raw[pos:]))
            return segments, comments
        start = match.start()
        segments.append((pos, raw[pos:start]))
        comments += 1
        if raw[start] == ';':
            return segments, comments
        close = raw.find(')', start + 1)
        if close < 0:
            raise _error(file, line, start + 1, '', "comment '(' is not closed on its line")
        nested = raw.find('(', start + 1, close)
        if nested >= 0:
            raise _error(file, line, nested + 1, '', "'(' inside a comment (comments do not nest)")
        pos = close + 1


def _bad_character(char: str) -> str:
    if char == '#':
        return 'parameters (#) are not supported'
    if char == '[':
        return 'expressions ([...]) are not supported'
    if char == '/':
        return "block delete '/' must be the first character of the line"
    if char == '%':
        return "'%' must be alone on its line"
    if char in '+-.0123456789':
        return 'a number with no word letter before it'
    return f'{char!r} is not a word letter'


def lex_line(raw: str, file: str, line: int) -> LexedLine:
    """Splits one program line into words.

    Whitespace outside comments is ignored, also inside numbers (``X 1 0`` is ``X10``), as
    LinuxCNC does; a comment separates words. Letters are upper-cased.

    Args:
        raw: The line, without its line end.
        file: The program's file name (for errors).
        line: The 1-based line number (for errors).

    Returns:
        The words, the number of comments and whether the line starts with '/'.

    Raises:
        ProgramError: An unclosed or nested comment, a bad number, a character that is not
            part of a word, an O-word, a parameter or an expression.
    """
    segments, comments = _segments(raw, file, line)
    block_delete = False
    first_offset, first_text = segments[0]
    stripped = first_text.lstrip()
    if stripped.startswith('/'):
        block_delete = True
        cut = len(first_text) - len(stripped) + 1
        segments[0] = (first_offset + cut, first_text[cut:])
    words: list[Word] = []
    for offset, text in segments:
        compact = ''.join(text.split())
        if not compact:
            continue
        if len(compact) == len(text):
            columns: list[int] | None = None
        else:
            columns = [k for k, char in enumerate(text) if not char.isspace()]
        if not compact.isascii():
            index = next(k for k, char in enumerate(compact) if not char.isascii())
            column = offset + (index if columns is None else columns[index]) + 1
            raise _error(file, line, column, '', _bad_character(compact[index]))
        upper = compact.upper()
        pos = 0
        end = len(upper)
        while pos < end:
            column = offset + (pos if columns is None else columns[pos]) + 1
            char = upper[pos]
            if char == 'O':
                raise _error(file, line, column, 'O',
                             'O-words (subroutines and control flow) are not supported')
            match = _WORD_RE.match(upper, pos)
            if match is None:
                if not 'A' <= char <= 'Z':
                    raise _error(file, line, column, '', _bad_character(char))
                after = upper[pos + 1:pos + 2]
                if after in ('#', '['):
                    column = offset + (pos + 1 if columns is None else columns[pos + 1]) + 1
                    raise _error(file, line, column, '', _bad_character(after))
                raise _error(file, line, column, char, f'bad number after {char}')
            stop = match.end()
            if stop < end and upper[stop] == '.':
                raise _error(file, line, column, upper[pos:stop + 1], 'bad number')
            words.append(Word(match[1], float(match[2]), match[0], column))
            pos = stop
    return LexedLine(tuple(words), comments, block_delete)
