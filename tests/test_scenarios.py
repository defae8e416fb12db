"""The tests' scenario builders (:mod:`tests.scenarios`): what they write loads, every override reaches the loaded
scenario, and a message about a key names that key's line in the text."""

from __future__ import annotations

import math

import pytest

from sim.core.errors import ScenarioError
from sim.io.scenario import load_scenario_text
from tests.scenarios import import_scenario_head, small_scenario


def test_the_small_scenario_loads_as_written():
    scn = load_scenario_text(small_scenario())
    assert scn.name == "small" and scn.seed == 5 and scn.duration_s == 0.25 * 86400.0
    assert scn.force_model.atmosphere == "exponential" and scn.force_model.h0_m == 500e3
    (shell,) = scn.shells
    assert (shell.kind, shell.total, shell.planes, shell.altitude_m) == ("walker-delta", 2, 2, 400e3)
    assert shell.inclination_rad == pytest.approx(math.radians(53.0)) and shell.id_prefix is None
    assert (scn.policy.kind, scn.policy.check_interval_s) == ("deadband", 7200.0)
    assert scn.policy.tables == {"deadband": {"max_decay_km": 0.05}}
    assert scn.output.sample_step_s == 300.0


def test_every_override_reaches_the_scenario():
    scn = load_scenario_text(small_scenario(name="A/B test", duration_days=0.6, seed=3, exponential_atmosphere=False,
                                            id_prefix="A/B", policy="none", check_interval_s=3600.0,
                                            max_decay_km=None, policy_tables='\n[policy.other]\nx = 1\n',
                                            sample_step_s=60.0))
    assert scn.name == "A/B test" and scn.seed == 3 and scn.duration_s == pytest.approx(0.6 * 86400.0)
    assert scn.force_model.rho0_kgpm3 is None  # no [force_model]: the loader's default atmosphere
    assert scn.shells[0].id_prefix == "A/B"
    assert (scn.policy.kind, scn.policy.check_interval_s) == ("none", 3600.0)
    assert scn.policy.tables == {"other": {"x": 1}}
    assert scn.output.sample_step_s == 60.0


@pytest.mark.parametrize("overrides, line, field", [
    ({"seed": -1}, "seed = -1", "scenario.seed"),
    ({"id_prefix": "RT", "sample_step_s": -300.0}, "sample_step_s = -300.0", "output.sample_step_s"),
    ({"exponential_atmosphere": False, "check_interval_s": 0.0}, "check_interval_s = 0.0",
     "policy.check_interval_s"),
])
def test_a_message_names_the_line_of_the_key_in_the_text(overrides, line, field):
    text = small_scenario(**overrides)
    with pytest.raises(ScenarioError) as err:
        load_scenario_text(text, "scn.toml")
    want = f"scn.toml:{text.splitlines().index(line) + 1}: {field}: "
    assert any(m.startswith(want) for m in err.value.messages), err.value.messages


def test_the_import_head_takes_the_imports_appended():
    text = import_scenario_head("2006-06-26T00:00:00Z", duration_days=2.0) + '\n[[imports]]\nfile = "x.tle"\n'
    with pytest.raises(ScenarioError) as err:
        load_scenario_text(text, "imp.toml")
    assert any(": imports[0].file: " in m for m in err.value.messages), err.value.messages
