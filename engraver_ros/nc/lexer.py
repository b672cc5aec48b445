"""RS-274/NGC lines -> words: comments, block delete, whitespace and number syntax."""

from __future__ import annotations

import re
from typing import NamedTuple, NoReturn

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


class Word(NamedTuple):
    """One word of a block: a letter and its number."""

    letter: str
    """Upper case, 'A'..'Z'."""
    value: float
    text: str
    """As written, upper case, without whitespace (e.g. 'G01', 'X-.5')."""
    column: int
    """1-based column of the letter in the line."""


class LexedLine(NamedTuple):
    """A line split into its words (comments removed)."""

    words: tuple[Word, ...]
    comments: int
    """How many comments, ``( ... )`` and ``;``, the line holds."""
    block_delete: bool
    """The line starts with '/'."""


# A letter and a number (optional sign, digits with an optional point, or a point and digits),
# whitespace allowed anywhere in between, as LinuxCNC ignores it outside comments.
# A token: blanks, then a word, a letter and its number (optional sign, digits with an optional
# point, or a point and digits; blanks allowed inside, as LinuxCNC ignores them outside
# comments), or any other character (an error). Matched against the upper-cased text.
_TOKEN_RE = re.compile(
    r'[ \t]*(?:([A-Z])[ \t]*([+-]?[ \t]*(?:[0-9](?:[ \t]*[0-9])*(?:[ \t]*\.(?:[ \t]*[0-9])*)?'
    r'|\.(?:[ \t]*[0-9])+))|(\S))')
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

    Spaces and tabs outside comments are ignored, also inside numbers (``X 1 0`` is ``X10``),
    as LinuxCNC does; a comment separates words. Letters are upper-cased.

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
        if not text.isascii():
            index = next(k for k, char in enumerate(text) if not char.isascii())
            raise _error(file, line, offset + index + 1, '', _bad_character(text[index]))
        upper = text.upper()
        last_end = -1
        for match in _TOKEN_RE.finditer(upper):
            letter = match[1]
            if letter is None:
                _raise_at(upper, match.start(3), last_end, offset, file, line, words)
            column = offset + match.start(1) + 1
            if letter == 'O':
                raise _error(file, line, column, 'O',
                             'O-words (subroutines and control flow) are not supported')
            number = match[2]
            if ' ' in number or '\t' in number:
                number = ''.join(number.split())
            words.append(Word(letter, float(number), letter + number, column))
            last_end = match.end()
    return LexedLine(tuple(words), comments, block_delete)


def _raise_at(upper: str, index: int, last_end: int, offset: int, file: str, line: int,
              words: list[Word]) -> NoReturn:
    """Raises the error at ``upper[index]``, where no word starts."""
    char = upper[index]
    column = offset + index + 1
    if char in '.0123456789' and index == last_end and words:
        word = words[-1]
        raise _error(file, line, word.column, word.text + char, 'bad number')
    if 'A' <= char <= 'Z':
        if char == 'O':
            raise _error(file, line, column, 'O',
                         'O-words (subroutines and control flow) are not supported')
        after = upper[index + 1:].lstrip(' \t')
        if after[:1] in ('#', '['):
            raise _error(file, line, offset + len(upper) - len(after) + 1, '',
                         _bad_character(after[0]))
        raise _error(file, line, column, char, f'bad number after {char}')
    raise _error(file, line, column, '', _bad_character(char))
