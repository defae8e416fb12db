"""Both keeping policies: their configs, a 24-satellite shell under each, and bit-identical resumed runs."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from policies.base import validate_policy_table
from sim.core.errors import ConfigError
from tests.policies.scenarios import boxed
from tests.scenarios import WALKER_4_550


def test_policy_configs_reject_unknown_keys_and_bad_values():
    with pytest.raises(ConfigError, match="unknown key"):
        validate_policy_table("absolute", {"along_track_box": 10})
    with pytest.raises(ConfigError, match="along_track_box_km"):
        validate_policy_table("absolute", {"along_track_box_km": -1.0})
    with pytest.raises(ConfigError, match="common_mode"):
        validate_policy_table("relative", {"common_mode": "sometimes"})
    cfg = validate_policy_table("relative", {"spacing_box_km": 5.0, "altitude_band_km": [530.0, 560.0]})
    assert cfg.spacing_box_m == 5000.0 and cfg.altitude_band_m == (530e3, 560e3)
    cfg = validate_policy_table("absolute", {"along_track_box_m": 2500.0})
    assert cfg.along_track_box_m == 2500.0


@pytest.mark.slow
def test_shell_keeps_every_box_under_both_policies(tmp_path):
    """24-satellite shell, both policies: every box held at every sample after acquisition."""
    from sim.jobs.compare import compare
    from sim.jobs.demo import bundled_scenario

    table = compare(bundled_scenario(), ["absolute", "relative"], tmp_path / "cmp", years=0.25, workers=2)
    assert set(table["policy"]) == {"absolute", "relative"}
    for policy in ("absolute", "relative"):
        doc = json.loads((tmp_path / "cmp" / policy / "summary.json").read_text())
        assert all(s["time_in_box_fraction"] == 1.0 for s in doc["satellites"]), policy
    absolute = table.set_index("policy").loc["absolute", "dv_per_sat_per_year_mps"]
    relative = table.set_index("policy").loc["relative", "dv_per_sat_per_year_mps"]
    assert relative < absolute
    for name in ("comparison.csv", "cumulative_dv.png", "deviation_envelopes.png", "dv_per_satellite.png"):
        assert (tmp_path / "cmp" / name).stat().st_size > 0


def test_resumed_absolute_and_relative_runs_give_identical_tables(tmp_path):
    """OSQP warm starts are part of the checkpoint, so resumed plans are bit-identical."""
    from sim.jobs.run import RunInterrupted, run

    text = boxed(10.0, 2.0)
    text = text.replace("propellant_kg = 20.0", """propellant_kg = 20.0
ballistic_spread_frac = 0.3
injection_sigma_a_m = 30.0""").replace('[[satellites]]', WALKER_4_550 + '[[satellites]]')
    for policy in ("absolute", "relative"):
        path = tmp_path / f"{policy}.toml"
        path.write_text(text.replace('kind = "absolute"', f'kind = "{policy}"')
                        + "[policy.relative]\nspacing_box_km = 1.0\n")
        run(path, tmp_path / f"{policy}-full", progress=False)
        with pytest.raises(RunInterrupted):
            run(path, tmp_path / f"{policy}-cut", progress=False, stop_after_samples=250)
        run(None, tmp_path / f"{policy}-cut", resume=True, progress=False)
        for name in ("samples", "manoeuvres", "events"):
            full = pd.read_parquet(tmp_path / f"{policy}-full" / f"{name}.parquet")
            cut = pd.read_parquet(tmp_path / f"{policy}-cut" / f"{name}.parquet")
            pd.testing.assert_frame_equal(full, cut, check_exact=True)
        assert len(pd.read_parquet(tmp_path / f"{policy}-full" / "manoeuvres.parquet")) > 0
