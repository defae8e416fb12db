"""The scenario file: TOML in, one validated :class:`Scenario` in SI units out.

:func:`load_scenario` (a file) and :func:`load_scenario_text` (a string) check every key against the field
tables of :mod:`sim.io.schema.fields` (types, units, ranges, cross-field checks) and report every problem at
once, as ``file:line: section.key: message``; :func:`apply_overrides` changes duration, policy or seed of a
loaded scenario (the command-line overrides) and validates again what it changed; :func:`field_name` is a
key's dotted name. Import from here."""

from __future__ import annotations

from sim.io.scenario.loader import apply_overrides, field_name, load_scenario, load_scenario_text
from sim.io.scenario.records import Scenario

__all__ = [
    "Scenario",
    "apply_overrides",
    "field_name",
    "load_scenario",
    "load_scenario_text",
]
