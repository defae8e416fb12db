"""The small scenarios the tests build as TOML text: one builder each, keyword overrides for what a test varies.

- :func:`small_scenario`: two satellites, one in each of two planes of a 400 km, 53 deg Walker-delta shell,
  a few hours under an exponential atmosphere, kept by the deadband policy: the smallest run that samples,
  checkpoints and manoeuvres (the run-lifecycle, robustness, security, export and CCSDS round-trip tests and
  the fuzz harness's ``outpath`` and ``finalize`` targets run it);
- :func:`import_scenario_head`: the ``[scenario]`` and ``[spacecraft]`` tables of a scenario whose satellites
  come from ``[[imports]]`` tables, which the caller appends.

The layout is fixed: one key a line, the tables in the order below with a blank line between them, the text
starting with an empty line. A message ``<file>:<line>: ...`` about a key therefore names the line of that key
in the returned text (``text.splitlines().index(...) + 1``), whatever values are given; the optional parts
(``[force_model]``, ``id_prefix``, ``[policy.deadband]``, ``policy_tables``) add lines where they stand.
"""

from __future__ import annotations

import json
from pathlib import Path

#: Exponential atmosphere fitted at 500 km (Vallado 4th ed. table 8-4: rho0 at 500 km, scale height 63.822 km):
#: the ``[force_model]`` keys every small test scenario flies in.
EXPONENTIAL_500KM_KEYS = """atmosphere = "exponential"
rho0_kgpm3 = 6.967e-13
h0_km = 500.0
scale_height_km = 63.822
"""
#: The same as a whole ``[force_model]`` section (followed by a blank line).
EXPONENTIAL_500KM = "[force_model]\n" + EXPONENTIAL_500KM_KEYS + "\n"
#: The 4-satellite Walker 4/2/1 shell at 550 km, 53 deg (a ``[[shells]]`` table).
WALKER_4_550 = """[[shells]]
kind = "walker-delta"
altitude_km = 550.0
inclination_deg = 53.0
total = 4
planes = 2
phasing = 1
"""
#: The 260 kg, 2.6 m^2 cold-gas spacecraft of the keeping tests (``[spacecraft]`` keys).
SPACECRAFT_260KG = """mass_kg = 260.0
drag_area_m2 = 2.6
cd = 2.2
isp_s = 220.0
propellant_kg = 20.0
"""


def _toml_string(value: str) -> str:
    """A TOML basic string: JSON's escapes are TOML's (non-ASCII text is written as it is)."""
    return json.dumps(value, ensure_ascii=False)


def small_scenario(*, name: str = "small", duration_days: float = 0.25, seed: int = 5,
                   exponential_atmosphere: bool = True, id_prefix: str | None = None, policy: str = "deadband",
                   check_interval_s: float = 7200.0, max_decay_km: float | None = 0.05, policy_tables: str = "",
                   sample_step_s: float = 300.0) -> str:
    """The two-satellite deadband scenario as TOML text.

    ``exponential_atmosphere=False`` leaves out ``[force_model]`` (the loader's default force model);
    ``id_prefix`` names the satellites ``<prefix>-...`` instead of ``P<plane>-S<slot>``; ``max_decay_km=None``
    leaves out ``[policy.deadband]`` (the policy's defaults); ``policy_tables`` is TOML text put after the
    policy tables (more ``[policy.<name>]`` sub-tables), starting with an empty line when it is not empty.
    """
    force = EXPONENTIAL_500KM if exponential_atmosphere else ""
    prefix = f"id_prefix = {_toml_string(id_prefix)}\n" if id_prefix is not None else ""
    deadband = f"\n[policy.deadband]\nmax_decay_km = {max_decay_km}\n" if max_decay_km is not None else ""
    return f"""
[scenario]
name = {_toml_string(name)}
epoch_utc = "2026-01-01T00:00:00Z"
duration_days = {duration_days}
seed = {seed}

{force}[spacecraft]
mass_kg = 260.0
drag_area_m2 = 10.0
propellant_kg = 20.0

[[shells]]
kind = "walker-delta"
altitude_km = 400.0
inclination_deg = 53.0
total = 2
planes = 2
phasing = 0
{prefix}
[policy]
kind = {_toml_string(policy)}
check_interval_s = {check_interval_s}
{deadband}{policy_tables}
[output]
sample_step_s = {sample_step_s}
"""


def write_small_scenario(path: Path, **overrides) -> Path:
    """Write :func:`small_scenario` (with ``overrides``) to ``path``; the path."""
    path.write_text(small_scenario(**overrides))
    return path


def import_scenario_head(epoch_utc: str, duration_days: float = 1.0) -> str:
    """``[scenario]`` and ``[spacecraft]`` of a scenario whose satellites are imported: a 100 kg spacecraft with
    1 m^2 of drag area and 1 kg of propellant; the ``[[imports]]`` tables are the caller's to append."""
    return f"""
[scenario]
epoch_utc = {_toml_string(epoch_utc)}
duration_days = {duration_days}

[spacecraft]
mass_kg = 100.0
drag_area_m2 = 1.0
propellant_kg = 1.0
"""
