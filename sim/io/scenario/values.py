"""One scenario value: check a raw TOML value against its :class:`sim.io.schema.fields.Field`, convert it to SI.

A bad value raises the private ``Bad`` (its message, and the index for an array element); the table
walker (:mod:`sim.io.scenario.tables`) turns it into a ``file:line`` problem.
"""

from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path

import numpy as np

from sim.core.time import parse_epoch_utc
from sim.io.schema import fields as S


class Bad(Exception):
    def __init__(self, message: str, index: int | None = None) -> None:
        super().__init__(message)
        self.message, self.index = message, index


def describe(x) -> str:
    if isinstance(x, bool):
        return f"boolean {str(x).lower()}"
    names = [(int, "integer"), (float, "float"), (str, "string"), (list, "array"), (dict, "table"),
             (_dt.datetime, "date-time"), (_dt.date, "date"), (_dt.time, "time")]
    name = next((n for t, n in names if isinstance(x, t)), type(x).__name__)
    if isinstance(x, (_dt.date, _dt.time)):
        return f"{name} {x.isoformat()}"
    return name if isinstance(x, (list, dict)) else f"{name} {x!r}"


def _bounds_text(f: S.Field, unit: S.Unit) -> str:
    return f.bounds_text(f.unit.to_si / unit.to_si) + (f" ({unit.label})" if unit.label else "")


def _out_of_bounds(f: S.Field, unit: S.Unit, raw, index: int | None = None) -> Bad:
    """The problem of a value outside the bounds of ``f``: the range, the value as written and the reason the range
    has (``f.why``, the plausible range of :data:`sim.core.plausible.PLAUSIBLE`), if any."""
    return Bad(f"{_bounds_text(f, unit)}, got {raw!r}" + (f" ({f.why})" if f.why else ""), index)


def number_value(f: S.Field, raw, unit: S.Unit, index: int | None = None) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise Bad(f"must be a number, got {describe(raw)}", index)
    try:
        x = float(raw)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise Bad(f"must be a finite number, got {raw!r}", index)
    x_si = x * unit.to_si
    if not math.isfinite(x_si):
        raise Bad(f"must be a finite number, got {raw!r} (beyond the float range in {unit.si or 'SI'})", index)
    if not f.admits(x_si, f.unit.to_si):
        raise _out_of_bounds(f, unit, raw, index)
    return x_si


def _epoch(raw) -> tuple[str, np.datetime64]:
    if isinstance(raw, _dt.datetime):
        if raw.tzinfo is None or raw.utcoffset() != _dt.timedelta(0):
            raise Bad(f"give the epoch in UTC with a trailing Z, got {raw.isoformat()}")
        raw = raw.replace(tzinfo=None).isoformat() + "Z"
    if not isinstance(raw, str):
        raise Bad(f"must be an ISO-8601 UTC epoch like \"2026-01-01T00:00:00Z\", got {describe(raw)}")
    try:
        epoch = parse_epoch_utc(raw)
    except (ValueError, OverflowError):
        raise Bad(f"must be an ISO-8601 UTC epoch like \"2026-01-01T00:00:00Z\", got {raw!r}") from None
    text = np.datetime_as_string(epoch, unit="ns")
    if text[:10] != raw.strip()[:10]:  # datetime64[ns] wraps silently outside its span
        raise Bad(f"must be within 1678-2261 (the span of int64 nanoseconds), got {raw!r}")
    return (text.rstrip("0").rstrip(".") if "." in text else text) + "Z", epoch


def convert_value(f: S.Field, key: str, raw, ctx: dict):
    """Check one raw value against its field; return it in SI (tuples for arrays) or raise ``Bad``."""
    unit = S.unit_of(key)
    kind = f.kind
    if kind == "bool":
        if not isinstance(raw, bool):
            raise Bad(f"must be true or false, got {describe(raw)}")
        return raw
    if kind == "int":
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise Bad(f"must be an integer, got {describe(raw)}")
        if not f.admits(raw, f.unit.to_si):
            raise _out_of_bounds(f, unit, raw)
        return raw
    if kind == "float":
        return number_value(f, raw, unit)
    if kind in ("str", "path"):
        if not isinstance(raw, str):
            raise Bad(f"must be a string, got {describe(raw)}")
        if f.choices and raw not in f.choices:
            raise Bad(f"must be one of {', '.join(map(repr, f.choices))}, got {raw!r}")
        if kind == "path":
            if not raw.strip():
                raise Bad("must be a file name, got ''")
            p = Path(raw)
            p = (p if p.is_absolute() else Path(ctx["base_dir"]) / p).resolve()
            if not p.is_file():
                raise Bad(f"file not found: {raw!r} (looked for {p})")
            return str(p)
        return raw
    if kind == "epoch":
        return _epoch(raw)[0]
    if not isinstance(raw, list):
        raise Bad(f"must be an array, got {describe(raw)}")
    if kind == "strs":
        for j, x in enumerate(raw):
            if not isinstance(x, str):
                raise Bad(f"must be a string, got {describe(x)}", j)
            if f.choices and x not in f.choices:
                raise Bad(f"must be one of {', '.join(map(repr, f.choices))}, got {x!r}", j)
        return tuple(raw)
    if f.length is not None and len(raw) != f.length:
        raise Bad(f"must be an array of {f.length} numbers, got {len(raw)}")
    return tuple(number_value(f, x, unit, j) for j, x in enumerate(raw))


def default(f: S.Field, ctx: dict):
    d = f.default
    if d is None:
        return None
    if f.kind == "epoch":
        return _epoch(d)[0]
    if f.kind == "floats":
        return tuple(float(x) * f.unit.to_si for x in d)
    if f.kind == "strs":
        return tuple(d)
    return float(d) * f.unit.to_si if f.kind == "float" else d
