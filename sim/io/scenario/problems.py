"""Problems found in a scenario: collect them by key path, report them as ``file:line: field: message``.

Every problem of a file is gathered first (:class:`Collector`), then raised at once as a
:class:`sim.core.errors.ScenarioError`, sorted by line (:func:`raise_collected`).
"""

from __future__ import annotations

from sim.core.errors import ScenarioError
from sim.io.tomlpos import TomlLocator


class Collector:
    """Problems found so far, each ``(path, message)``."""

    def __init__(self) -> None:
        self.items: list[tuple[tuple, str | None, str]] = []

    def add(self, path: tuple, message: str, field: str | None = None) -> None:
        """One problem at key ``path``; ``field`` names it when that differs from the path."""
        self.items.append((tuple(path), field, message))


def field_name(path) -> str:
    """``("shells", 0, "altitude_km") -> "shells[0].altitude_km"``."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def raise_collected(errors: Collector, source: str, text: str | None) -> None:
    locator = TomlLocator(text) if text is not None else None
    rows = []
    for order, (path, field, message) in enumerate(errors.items):
        line = locator.line(path) if locator else 1
        rows.append((line, order, f"{source}:{line}: {field or field_name(path)}: {message}"))
    raise ScenarioError(list(dict.fromkeys(m for _, _, m in sorted(rows))))

