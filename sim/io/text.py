"""Reading input documents: read the file, decode UTF-8, parse, and report a failure with ``file:line``.

Every reader (scenario TOML, propagate and Pc JSON, revisit cases, imports) goes through :func:`read_text` and
:func:`parse_text` (or both at once, :func:`read_document`). Each keeps its own message form: it passes
:class:`ReadMessages`, three templates filled from a :class:`TextProblem` (``{source}``, ``{path}``, ``{line}``,
``{column}``, ``{byte}``, ``{reason}``, ``{position}``, ``{error}``), and the exception type it raises.
"""

from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any


class TextFileError(Exception):
    """The file could not be read (``line`` is None) or is not UTF-8 text (``line``/``column`` of the byte)."""

    def __init__(self, path: Path, reason: str, line: int | None = None, column: int | None = None,
                 byte: int | None = None) -> None:
        self.path, self.reason, self.line, self.column, self.byte = path, reason, line, column, byte
        super().__init__(f"{path}: {reason}")


def read_utf8(path) -> str:
    """The file's text; raises :class:`TextFileError` if it cannot be read or is not UTF-8."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise TextFileError(p, f"cannot read ({exc.strerror or exc})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        column = exc.start - raw.rfind(b"\n", 0, exc.start)
        raise TextFileError(p, "not UTF-8 text", line, column, exc.start) from None


#: Nesting depth of arrays / tables (JSON ``[``/``{``, TOML ``[``/``{``) beyond which a document is refused.
MAX_NESTING = 100


def deep_nesting(text: str, limit: int = MAX_NESTING, toml: bool = False) -> tuple[int, int] | None:
    """``(line, column)`` (1-based) where ``text`` first nests brackets deeper than ``limit``, else None.

    A scan of ``[``/``{`` against ``]``/``}`` outside strings (``"..."`` with backslash escapes; for TOML also
    ``'...'`` and ``#`` comments), to locate what made a recursive parser give up; not a validator.
    """
    depth, line, col, i, n = 0, 1, 0, 0, len(text)
    quote = None
    while i < n:
        ch = text[i]
        col += 1
        if ch == "\n":
            line, col = line + 1, 0
            if quote == "'":
                quote = None
        elif quote is not None:
            if ch == "\\" and quote == '"':
                i += 1
                col += 1
            elif ch == quote:
                quote = None
        elif ch == '"' or (toml and ch == "'"):
            quote = ch
        elif toml and ch == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif ch in "[{":
            depth += 1
            if depth > limit:
                return line, col
        elif ch in "]}":
            depth = max(depth - 1, 0)
        i += 1
    return None


def nesting_message(path, toml: bool) -> tuple[int, str]:
    """``(line, message)`` for a document a recursive parser could not read (RecursionError)."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError:
        text = ""
    where = deep_nesting(text, toml=toml)
    line, col = where if where is not None else (1, 1)
    return line, f"nested deeper than {MAX_NESTING} levels of arrays or tables (at line {line} column {col})"


@dataclass(frozen=True)
class TextProblem:
    """Why a document could not be read.

    ``stage`` is ``"read"`` (the file), ``"encoding"`` (not UTF-8) or ``"syntax"`` (the parser refused it);
    ``line`` (1-based; 1 for a file that cannot be read), ``column`` and ``byte`` where known; ``reason`` is
    the cause without its position, ``error`` the parser's whole message.
    """

    stage: str
    reason: str
    line: int = 1
    column: int | None = None
    byte: int | None = None
    error: str = ""

    @property
    def position(self) -> str:
        """``"column C"``, or ``"at end of file"`` when the parser gives no column."""
        return f"column {self.column}" if self.column is not None else "at end of file"


@dataclass(frozen=True)
class ReadMessages:
    """A reader's message form for each stage of :class:`TextProblem` (``str.format`` templates)."""

    read: str
    encoding: str
    syntax: str = ""

    def text(self, problem: TextProblem, source: str, path) -> str:
        template = {"read": self.read, "encoding": self.encoding, "syntax": self.syntax}[problem.stage]
        return template.format(source=source, path=path, position=problem.position, **asdict(problem))


#: Turns a finished message into the reader's exception.
Raise = Callable[[str], Exception]


def _toml_problem(exc: tomllib.TOMLDecodeError, text: str) -> TextProblem:
    msg = str(exc)
    m = re.search(r"\s*\(at line (\d+), column (\d+)\)$", msg)
    if m:
        return TextProblem("syntax", msg[:m.start()], int(m[1]), int(m[2]), error=msg)
    m = re.search(r"\s*\(at end of document\)$", msg)
    return TextProblem("syntax", msg[:m.start()] if m else msg, text.count("\n") + 1, error=msg)


def read_text(path, source: str, messages: ReadMessages, error: Raise) -> str:
    """The UTF-8 text of ``path``; raises ``error(message)`` if it cannot be read or decoded.

    ``source`` is the name the messages give the file (``{source}``; ``{path}`` is the path as given).
    """
    try:
        return read_utf8(path)
    except TextFileError as exc:
        stage = "read" if exc.line is None else "encoding"
        problem = TextProblem(stage, exc.reason, exc.line or 1, exc.column, exc.byte)
        raise error(messages.text(problem, source, path)) from None


def parse_text(text: str, parse: Callable[[str], Any], source: str, messages: ReadMessages, error: Raise,
               path=None) -> Any:
    """``parse(text)`` (``json.loads`` or ``tomllib.loads``); a syntax error raises ``error(message)``."""
    try:
        return parse(text)
    except json.JSONDecodeError as exc:
        problem = TextProblem("syntax", exc.msg, exc.lineno, exc.colno, error=str(exc))
    except tomllib.TOMLDecodeError as exc:
        problem = _toml_problem(exc, text)
    raise error(messages.text(problem, source, path if path is not None else source))


def read_document(path, parse: Callable[[str], Any], source: str, messages: ReadMessages, error: Raise) -> Any:
    """:func:`read_text` then :func:`parse_text`: the parsed document of ``path``."""
    return parse_text(read_text(path, source, messages, error), parse, source, messages, error, path)
