"""Building blocks of every declared input format: key-name unit suffixes, :class:`Field`, :class:`Section`.

:data:`UNITS` is keepsim's one unit table (key suffix -> SI twin, factor, label): the scenario, the policy
tables (:class:`policies.base.Param`), the sweep's ``--vary`` keys, the propagate JSON, the Pc and revisit
cases read their units from it. A :class:`Field` is one key (its type, unit suffix, range, default and doc); a
:class:`Section` is one table of fields with its cross-field *checks* (``check(v, ctx) -> [(si_key, message)]``,
see :mod:`sim.io.schema.fields`). The scenario's tables are declared in :mod:`sim.io.schema.fields`, the other
inputs' next to their readers (:mod:`sim.io.propagate_input`, :mod:`sim.conjunction.pc.case`,
:mod:`sim.jobs.revisit`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Unit:
    """A key-name unit suffix: the SI suffix of its twin, the factor to SI, the label in messages."""

    si: str
    to_si: float
    label: str


UNITS: dict[str, Unit] = {
    "m": Unit("m", 1.0, "m"), "km": Unit("m", 1e3, "km"),
    "rad": Unit("rad", 1.0, "rad"), "deg": Unit("rad", math.pi / 180.0, "deg"),
    "s": Unit("s", 1.0, "s"), "h": Unit("s", 3600.0, "h"), "days": Unit("s", 86400.0, "days"),
    "kg": Unit("kg", 1.0, "kg"), "m2": Unit("m2", 1.0, "m^2"), "kgpm3": Unit("kgpm3", 1.0, "kg/m^3"),
    "n": Unit("n", 1.0, "N"), "mps": Unit("mps", 1.0, "m/s"), "kmps": Unit("mps", 1e3, "km/s"),
    "radps": Unit("radps", 1.0, "rad/s"), "m3ps2": Unit("m3ps2", 1.0, "m^3/s^2"),
    "sfu": Unit("sfu", 1.0, "sfu"), "frac": Unit("frac", 1.0, "fraction"),
}
NO_UNIT = Unit("", 1.0, "")


def split_unit(key: str) -> tuple[str, str]:
    """``"altitude_km" -> ("altitude", "km")``; ``("e", "")`` for a dimensionless key."""
    base, _, suffix = key.rpartition("_")
    return (base, suffix) if base and suffix in UNITS else (key, "")


def unit_of(key: str) -> Unit:
    """The :class:`Unit` of a key name (:data:`NO_UNIT` when it has no unit suffix)."""
    return UNITS.get(split_unit(key)[1], NO_UNIT)


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: Default of a key that must be given (when its ``when`` condition holds).
REQUIRED: Any = _Required()

KINDS = ("float", "int", "bool", "str", "epoch", "path", "floats", "strs", "float_rows")


@dataclass(frozen=True)
class Field:
    """One key of a section.

    Attributes
    ----------
    key : the key as documented, unit suffix included (``"altitude_km"``).
    kind : ``float`` (int or float), ``int``, ``bool``, ``str``, ``epoch`` (ISO-8601 UTC string or
        TOML date-time), ``path`` (relative to the scenario file; must exist), ``floats`` (array of
        numbers, ``length`` long), ``strs`` (array of strings), ``float_rows`` (a list of rows of ``length``
        numbers; policy tables only).
    doc : one-line description for the reference.
    default : a value in the declared unit, ``None`` (optional, absent stays ``None``) or
        :data:`REQUIRED`.
    gt, ge, lt, le : bounds in the declared unit (each element for ``floats``).
    choices : allowed values of a ``str`` (or each element of ``strs``).
    when : ``((key, (values...)), ...)``: the key only applies when every listed earlier key of the same
        section has one of the values; it is rejected otherwise. A key may be declared twice with
        disjoint conditions (a different default per kind).
    why : the reason for the bounds, added to the message of a value outside them (a plausible range of
        :data:`sim.core.plausible.PLAUSIBLE`: ``**PLAUSIBLE["mu_m3ps2"].bounds()``).
    """

    key: str
    kind: str
    doc: str
    default: Any = None
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple = ()
    length: int | None = None
    when: tuple = ()
    why: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"Field {self.key}: kind must be one of {KINDS}, got {self.kind!r}")

    @property
    def unit(self) -> Unit:
        return unit_of(self.key)

    @property
    def si_key(self) -> str:
        """The key under which the SI value is stored (``altitude_m``)."""
        base, suffix = split_unit(self.key)
        return f"{base}_{UNITS[suffix].si}" if suffix else self.key

    def admits(self, x: float, to_si: float = 1.0) -> bool:
        """Whether ``x`` is within the bounds: ``x`` in the declared unit (``to_si = 1``) or in SI
        (``to_si = self.unit.to_si``, the factor the bounds are scaled by)."""
        return ((self.gt is None or x > self.gt * to_si) and (self.ge is None or x >= self.ge * to_si)
                and (self.lt is None or x < self.lt * to_si) and (self.le is None or x <= self.le * to_si))

    def interval(self, scale: float = 1.0, number: Callable[[float], str] = "{:.10g}".format) -> str:
        """The bounds as text, times ``scale``, each written by ``number`` (``"(0, 36525]"``, ``">= 1"``; ``""``
        when unbounded): the open side of the strict bound where both are given."""
        lo = ("(", ">", self.gt) if self.gt is not None else ("[", ">=", self.ge) if self.ge is not None else None
        hi = (")", "<", self.lt) if self.lt is not None else ("]", "<=", self.le) if self.le is not None else None
        if lo and hi:
            return f"{lo[0]}{number(lo[2] * scale)}, {number(hi[2] * scale)}{hi[0]}"
        one = lo or hi
        return f"{one[1]} {number(one[2] * scale)}" if one else ""

    def bounds_text(self, scale: float = 1.0, number: Callable[[float], str] = "{:.10g}".format) -> str:
        """``"must be in [lo, hi]"`` or ``"must be >= lo"`` (:meth:`interval`), the start of an out-of-bounds
        message (each reader adds the unit in its own way)."""
        interval = self.interval(scale, number)
        return f"must be in {interval}" if interval[:1] in ("(", "[") else f"must be {interval}"

    @property
    def input_keys(self) -> tuple[str, ...]:
        """Names accepted in a file: the declared key and, if different, its SI twin."""
        return (self.key,) if self.si_key == self.key else (self.key, self.si_key)


@dataclass(frozen=True)
class Section:
    """One section of the file.

    Attributes
    ----------
    name : the TOML table name.
    doc : one-line description.
    fields : its keys.
    array : ``[[name]]`` (array of tables) rather than ``[name]``.
    required : the section must be present.
    inherit : name of a section whose every key may be overridden here (defaults: its values).
    one_of : ``((keys, required), ...)``: at most one of ``keys`` may be given (exactly one if required).
    checks : cross-field checks, see the module docstring.
    prepare : ``prepare(raw) -> raw`` run before the fields (infer a key from the others).
    finish : ``finish(v, ctx)`` run after the checks, may rewrite SI values (``altitude -> a``).
    open_tables : sub-tables are kept as raw tables rather than rejected as unknown keys.
    removed : ``((key, message), ...)``: keys no longer read; a file that has one gets its message (why it
        went) rather than "unknown key".
    """

    name: str
    doc: str
    fields: tuple[Field, ...]
    array: bool = False
    required: bool = False
    inherit: str | None = None
    one_of: tuple = ()
    checks: tuple[Callable, ...] = ()
    prepare: Callable | None = None
    finish: Callable | None = None
    open_tables: bool = False
    removed: tuple = ()

    def field_for(self, key: str) -> Field | None:
        """The first declared field that accepts ``key`` (either twin)."""
        for f in self.fields:
            if key in f.input_keys:
                return f
        return None
