"""Scenario files (TOML): load, validate every key with ``file:line`` messages, resolve to SI.

The format is declared in :mod:`sim.io.schema.fields`; this module walks it. A scenario is rejected before
the run with *all* of its problems, one ``file:line: field: message`` each, in a
:class:`sim.core.errors.ScenarioError` (never a traceback). A good one becomes a frozen :class:`Scenario`
tree in SI units (metres, radians, seconds, kilograms) whose :meth:`Scenario.resolved_dict` is the
fully resolved file (every default filled, SI keys), which loads back to an equal object.

Shells are validated and kept as parameters (the builders in ``constellations`` expand them); the
``ForceModelSpec`` record goes to the atmosphere factory as it is
(:func:`sim.forces.atmosphere.factory.atmosphere_from_settings`); policy sub-tables are validated by a hook the
caller passes in, once: ``Scenario.policy.configs`` holds what it returns (nothing for ``none``
without a table).

This module holds the public entry points and re-exports the parts: the record types
(:mod:`sim.io.scenario.records`), one value (:mod:`sim.io.scenario.values`), one table
(:mod:`sim.io.scenario.tables`), the whole file (:mod:`sim.io.scenario.resolve`) and the
problem report (:mod:`sim.io.scenario.problems`).

Examples
--------
>>> text = '''
... [scenario]
... epoch_utc = "2026-01-01T00:00:00Z"
... duration_days = 1.0
... [spacecraft]
... mass_kg = 260.0
... drag_area_m2 = 2.6
... propellant_kg = 20.0
... [[shells]]
... kind = "walker-delta"
... altitude_km = 550.0
... inclination_deg = 53.0
... total = 24
... planes = 3
... phasing = 1
... '''
>>> scn = load_scenario_text(text, "walker.toml")
>>> scn.duration_s, scn.shells[0].altitude_m, scn.shells[0].spacecraft.mass_kg
(86400.0, 550000.0, 260.0)
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any

from sim.core.constants import JULIAN_YEAR_S
from sim.core.errors import ScenarioError
from sim.io.scenario.problems import Collector, field_name, raise_collected
from sim.io.scenario.records import (
    RECORDS,
    ExecutionErrors,
    Fault,
    ForceModelSpec,
    Formation,
    Navigation,
    Output,
    PlaneBias,
    PolicySpec,
    Reentry,
    Satellite,
    Scenario,
    Screening,
    Shell,
    Spacecraft,
)
from sim.io.scenario.resolve import PolicyHook, keep_raw, resolve_scenario, validated_policy_configs
from sim.io.scenario.values import Bad, convert_value, number_value
from sim.io.schema import fields as S
from sim.io.text import ReadMessages, parse_text, read_text

COMMAND_LINE = "<command line>"
#: How a scenario that cannot be read or parsed is reported.
READ_MESSAGES = ReadMessages(read="{source}:1: file: {reason}", encoding="{source}:{line}: toml: not UTF-8 text",
                             syntax="{source}:{line}: toml: {reason} ({position})")

__all__ = [
    "COMMAND_LINE", "PolicyHook", "load_scenario_text", "load_scenario", "apply_overrides", "field_name",
    # the record types (sim.io.scenario.records)
    "RECORDS", "Scenario", "ForceModelSpec", "Spacecraft", "Shell", "PlaneBias", "Satellite", "PolicySpec", "Output",
    "ExecutionErrors", "Navigation", "Fault", "Reentry", "Screening", "Formation",
]


def load_scenario_text(text: str, name: str = "<scenario>", validate_policy: PolicyHook | None = None,
                       base_dir: str | Path | None = None) -> Scenario:
    """Load a scenario from TOML text; ``name`` is used in messages and ``base_dir`` (default: the
    directory of ``name``, else the working directory) resolves relative file names.

    Raises
    ------
    ScenarioError
        with every problem found, one ``name:line: field: message`` each.
    """
    data = parse_text(text, tomllib.loads, name, READ_MESSAGES, ScenarioError)
    if base_dir is None:
        base_dir = Path(name).parent if Path(name).parent.is_dir() else Path.cwd()
    errors = Collector()
    scenario = resolve_scenario(data, name, Path(base_dir).resolve(), validate_policy, errors)
    if scenario is None:
        raise_collected(errors, name, text)
    return scenario


def load_scenario(path: str | Path, validate_policy: PolicyHook | None = None) -> Scenario:
    """Load and validate a scenario file.

    Parameters
    ----------
    path : the TOML file; messages name it as given, relative file names inside resolve against its
        directory.
    validate_policy : ``validate_policy(kind, table) -> config`` for every ``[policy.<kind>]`` sub-table
        (and for the active kind with ``{}`` if it has none); raises :class:`sim.core.errors.ConfigError`,
        reported as ``file:line: policy.<kind>.<field>: message``. Default: keep the raw table.

    Raises
    ------
    ScenarioError
        with every problem found; never another exception for a bad file.
    """
    source = str(path)
    text = read_text(path, source, READ_MESSAGES, ScenarioError)
    return load_scenario_text(text, source, validate_policy, Path(path).resolve().parent)


def apply_overrides(scenario: Scenario, years: float | None = None, policy: str | None = None,
                    seed: int | None = None, validate_policy: PolicyHook | None = None) -> Scenario:
    """A copy with command-line overrides: duration in Julian years, active policy kind, seed.

    Raises ``ScenarioError`` (``<command line>:1: years: must be > 0 (years), got -1``) on a bad value.
    """
    errors = Collector()
    changes: dict[str, Any] = {}
    if years is not None:
        f = S.Field("years", "float", "", gt=0, le=100)
        try:
            changes["duration_s"] = number_value(f, years, S.Unit("s", 1.0, "years")) * JULIAN_YEAR_S
        except Bad as b:
            errors.add(("years",), b.message)
    if seed is not None:
        try:
            changes["seed"] = convert_value(S.SCENARIO.field_for("seed"), "seed", seed, {})
        except Bad as b:
            errors.add(("seed",), b.message)
    if policy is not None:
        p = scenario.policy or PolicySpec(kind="none", check_interval_s=86400.0)
        try:
            kind = convert_value(S.POLICY.field_for("kind"), "kind", policy, {})
            for _, message in S.POLICY.checks[0]({"kind": kind}, {}):
                raise Bad(message)
        except Bad as b:
            errors.add(("policy",), b.message)
        else:
            configs = dict(p.configs)
            if kind != "none" and kind not in configs:
                configs.update(validated_policy_configs(kind, {}, validate_policy or keep_raw, errors))
            changes["policy"] = dataclasses.replace(p, kind=kind, configs=configs)
    if errors.items:
        raise_collected(errors, COMMAND_LINE, None)
    return dataclasses.replace(scenario, **changes)
