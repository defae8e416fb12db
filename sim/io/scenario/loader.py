"""Scenario files (TOML): load, validate every key with ``file:line`` messages, resolve to SI.

The format is declared in :mod:`sim.io.schema.fields`; this module walks it. A scenario is rejected before
the run with *all* of its problems, one ``file:line: field: message`` each, in a
:class:`sim.core.errors.ScenarioError` (never a traceback). A good one becomes a frozen :class:`Scenario`
tree in SI units (metres, radians, seconds, kilograms) whose :meth:`Scenario.resolved_dict` is the
fully resolved file (every default filled, SI keys), which loads back to an equal object.

Shells are validated and kept as parameters (the builders in ``constellations`` expand them); the
atmosphere is described by a plain dict (:meth:`ForceModel.atmosphere_spec`) for the atmosphere
factory; policy sub-tables are validated by a hook the caller passes in.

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
from sim.io.scenario.problems import _Collector, _raise, _syntax_error, field_name
from sim.io.scenario.records import (
    RECORDS,
    ExecutionErrors,
    Fault,
    ForceModel,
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
from sim.io.scenario.resolve import PolicyHook, _keep_raw, _policy_configs, _resolve
from sim.io.scenario.values import _Bad, _convert, _number
from sim.io.schema import fields as S
from sim.io.text import TextFileError, read_utf8

COMMAND_LINE = "<command line>"

__all__ = [
    "COMMAND_LINE", "PolicyHook", "load_scenario_text", "load_scenario", "apply_overrides", "field_name",
    # the record types (sim.io.scenario.records)
    "RECORDS", "Scenario", "ForceModel", "Spacecraft", "Shell", "PlaneBias", "Satellite", "PolicySpec", "Output",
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
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _syntax_error(exc, name, text) from None
    if base_dir is None:
        base_dir = Path(name).parent if Path(name).parent.is_dir() else Path.cwd()
    errors = _Collector()
    scenario = _resolve(data, name, Path(base_dir).resolve(), validate_policy, errors)
    if scenario is None:
        _raise(errors, name, text)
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

    try:
        text = read_utf8(path)
    except TextFileError as exc:
        if exc.line is None:
            raise ScenarioError([f"{source}:1: file: {exc.reason}"]) from None
        raise ScenarioError([f"{source}:{exc.line}: toml: not UTF-8 text"]) from None
    return load_scenario_text(text, source, validate_policy, Path(path).resolve().parent)


def apply_overrides(scenario: Scenario, years: float | None = None, policy: str | None = None,
                    seed: int | None = None, validate_policy: PolicyHook | None = None) -> Scenario:
    """A copy with command-line overrides: duration in Julian years, active policy kind, seed.

    Raises ``ScenarioError`` (``<command line>:1: years: must be > 0 (years), got -1``) on a bad value.
    """
    errors = _Collector()
    changes: dict[str, Any] = {}
    if years is not None:
        f = S.Field("years", "float", "", gt=0, le=100)
        try:
            changes["duration_s"] = _number(f, years, S.Unit("s", 1.0, "years")) * JULIAN_YEAR_S
        except _Bad as b:
            errors.add(("years",), b.message)
    if seed is not None:
        try:
            changes["seed"] = _convert(S.SCENARIO.field_for("seed"), "seed", seed, {})
        except _Bad as b:
            errors.add(("seed",), b.message)
    if policy is not None:
        p = scenario.policy or PolicySpec(kind="none", check_interval_s=86400.0)
        try:
            kind = _convert(S.POLICY.field_for("kind"), "kind", policy, {})
            for _, message in S.POLICY.checks[0]({"kind": kind}, {}):
                raise _Bad(message)
        except _Bad as b:
            errors.add(("policy",), b.message)
        else:
            configs = dict(p.configs)
            if kind != "none" and kind not in configs:
                configs.update(_policy_configs(kind, {}, validate_policy or _keep_raw, errors))
            changes["policy"] = dataclasses.replace(p, kind=kind, configs=configs)
    if errors.items:
        _raise(errors, COMMAND_LINE, None)
    return dataclasses.replace(scenario, **changes)
