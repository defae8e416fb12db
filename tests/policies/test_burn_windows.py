"""The burn windows of the keeping plans: no burn in the Earth's shadow, none over a masked ground station,
and the validation of the station mask (:mod:`policies.keeping.burn_windows`)."""

from __future__ import annotations

import numpy as np
import pytest

from policies.base import validate_policy_table
from sim.core.errors import ConfigError
from tests.policies.scenarios import boxed, run_tables


def test_no_burn_in_eclipse_keeps_burns_in_sunlight(tmp_path):
    from sim.kernels.mean_elements import cartesian_to_mean
    from sim.kernels.shadow import in_earth_shadow

    extra = "no_burn_in_eclipse = true"
    summary, samples, man, _e = run_tables(tmp_path, boxed(12.0, 2.0, extra), "ecl")
    assert len(man) >= 2
    epoch = np.datetime64("2026-01-01T00:00:00", "ns")
    from sim.core.constants import EarthModel
    from sim.propagation.fleet import ForceModel, propagate_states

    earth = EarthModel()
    for _, row in man.iterrows():
        before = samples[samples["t_ns"] <= row["t_ns"]].iloc[-1]
        state0 = before[["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]].to_numpy(dtype=float)[None]
        dt = (row["t_ns"] - before["t_ns"]) / 1e9
        st = propagate_states(ForceModel(earth, None), state0, np.array([0.0, dt])).state_eci[0, -1]
        mean = cartesian_to_mean(st, earth)
        assert not in_earth_shadow(epoch, np.array([row["t_ns"] / 1e9]), mean, earth, np.array([mean[5]]))[0]


def _states_at_burns(samples, man, earth):
    """Inertial states at each manoeuvre time, propagated from the last sample before it."""
    from sim.propagation.fleet import ForceModel, propagate_states

    out = []
    for _, row in man.iterrows():
        before = samples[samples["t_ns"] <= row["t_ns"]].iloc[-1]
        state0 = before[["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]].to_numpy(dtype=float)[None]
        dt = (row["t_ns"] - before["t_ns"]) / 1e9
        out.append(propagate_states(ForceModel(earth, None), state0, np.array([0.0, dt])).state_eci[0, -1])
    return np.array(out)


def test_ground_station_mask_keeps_burns_out_of_contacts(tmp_path):
    """Four equatorial stations with a 5 deg mask cover about 40 % of the node slots: with the mask no
    burn is made over a station (to the mean-orbit prediction's accuracy), without it some are."""
    from sim.core.constants import EarthModel
    from sim.kernels.stations import elevation_rad

    stations = [[0.0, lon, 5.0] for lon in (0.0, 90.0, 180.0, 270.0)]
    earth = EarthModel()
    epoch = np.datetime64("2026-01-01T00:00:00", "ns")
    st_rad = np.deg2rad(np.array(stations))
    elev, in_box = {}, {}
    window = "window_orbits = 3"  # more slots to choose from when some are masked
    for name, extra in (("free", window), ("masked", f"{window}\nburn_mask_stations_deg = {stations}")):
        text = boxed(12.0, 2.0, extra)
        summary, samples, man, _e = run_tables(tmp_path, text, name)
        assert len(man[man["kind"] == "keeping"]) >= 4  # (and the fallback pairs obey the mask too)
        in_box[name] = summary["satellites"][0]["time_in_box_fraction"]
        states = _states_at_burns(samples, man, earth)
        elev[name] = np.rad2deg(elevation_rad(states[:, :3], epoch, man["t_ns"].to_numpy() / 1e9, st_rad, earth))
    assert np.any(elev["free"] >= 5.0)  # unmasked plans do burn in contacts
    assert np.all(elev["masked"] < 5.0 + 1.0)  # 1 deg: mean-orbit position (~10 km) seen near the horizon
    # some plans find no feasible impulses among the unmasked slots and take the logged fallback pair, which
    # restores a but not the phase (measured: twice in the 12 days, 96 % of the time in the box against 100 %)
    assert in_box["masked"] >= in_box["free"] - 0.1, in_box


def test_station_mask_is_validated():
    cfg = validate_policy_table("relative", {"burn_mask_stations_deg": [[52.2, 4.4, 5.0]]})
    np.testing.assert_allclose(cfg.burn_mask_stations_rad, np.deg2rad([[52.2, 4.4, 5.0]]))
    for policy in ("absolute", "relative"):
        for bad in ([[95.0, 0.0, 5.0]], [[0.0, 0.0, 90.0]], [[0.0, 0.0]], [], "here", [[0.0, 400.0, 5.0]]):
            with pytest.raises(ConfigError, match="burn_mask_stations_deg"):
                validate_policy_table(policy, {"burn_mask_stations_deg": bad})
