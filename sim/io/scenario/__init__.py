"""sim.io.scenario.loader."""

from __future__ import annotations

from sim.io.scenario.loader import apply_overrides, field_name, load_scenario, load_scenario_text

__all__ = [
    "apply_overrides",
    "field_name",
    "load_scenario",
    "load_scenario_text",
]
