"""The lexical unit shared by the CCSDS readers: one keyword line, and the format error naming its place.

The KVN lexer (:mod:`sim.io.ccsds.kvn`) and the XML one (:mod:`sim.io.ccsds.xml`) both produce
:class:`Line` records, so the message parsers (CDM, OEM, OPM) read either form the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.core.errors import KeepsimError


class CcsdsFormatError(KeepsimError, ValueError):
    """Malformed CCSDS message: ``"<source>:<line>: <keyword>: <message>"`` (line 0: whole file)."""

    def __init__(self, source: str, line: int, keyword: str, message: str) -> None:
        self.source, self.line, self.keyword = str(source), int(line), str(keyword)
        where = f"{self.source}:{self.line}" if self.line else self.source
        super().__init__(f"{where}: {self.keyword}: {message}" if keyword else f"{where}: {message}")


@dataclass(frozen=True)
class Line:
    """One line of a message: its number, keyword (None for a data row), value and unit."""

    no: int
    key: str | None  # None for a data line (OEM ephemeris/covariance rows)
    value: str
    unit: str | None
