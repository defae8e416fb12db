# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # TerraSAR-X / TanDEM-X: the helix, its J2 drift, keeping it, and the replay
#
# TanDEM-X flies around TerraSAR-X on a *helix*: their relative eccentricity and inclination vectors are
# parallel, so the radial and the cross-track separation never vanish at the same time (D'Amico &
# Montenbruck, "Proximity operations of formation-flying spacecraft using an eccentricity/inclination
# vector separation", JGCD 29(3), 2006). J2 turns the relative eccentricity vector at the perigee rate
# (about -3.5 deg/day at 97.4 deg) while the inclination vector stays put: left alone, the helix loses
# its safety within a month. This notebook walks through
#
# 1. the set-up (reference orbit, helix ROE, the bundled scenarios),
# 2. the uncontrolled drift,
# 3. formation keeping with the `formation` policy (chief: ground-track tube; deputy: ROE keeping with
#    an e/i safety bound; cold-gas finite burns),
# 4. the replay: the formation table and the Rerun recording.
#
# `HORIZON_DAYS` sets how long the runs are (the tests execute the notebook on a short horizon through
# the environment variable `TANDEM_X_HORIZON_DAYS`).

# %%
# ruff: noqa: E402
import os
import tempfile
from pathlib import Path

HORIZON_DAYS = float(os.environ.get("TANDEM_X_HORIZON_DAYS", "30"))
ROOT = Path.cwd() if (Path.cwd() / "constellations").is_dir() else Path.cwd().parent
OUT = Path(os.environ.get("TANDEM_X_OUT") or tempfile.mkdtemp(prefix="tandem_x_"))
print(f"horizon {HORIZON_DAYS:g} days, outputs in {OUT}")

# %% [markdown]
# ## 1. Set-up
#
# The reference orbit: sun-synchronous, 167 revolutions in 11 days, frozen eccentricity, ascending node
# at 18:00. Mean elements; the osculating semi-major axis at the node is ~9.4 km higher ("514 km").

# %%
import matplotlib.pyplot as plt
import numpy as np

from constellations.formation import tandem_formation
from sim.core.constants import DEFAULT_EARTH
from sim.kernels.roe import min_rn_separation_m, roe_stm_j2

f = tandem_formation()
chief = f.chief_mean
print(f"mean a = {chief[0] / 1e3:.3f} km, i = {np.rad2deg(chief[3]):.3f} deg, e = ({chief[1]:.2e}, {chief[2]:.2e})")
print("a * ROE (da, dlambda, dex, dey, dix, diy) [m]:", np.round(f.roe * chief[0], 3))
print(f"minimum radial-normal separation: {float(min_rn_separation_m(f.roe, chief[0])):.1f} m")
rate = roe_stm_j2(chief, [1.0])[0, 3, 2]
print(f"J2 rotation of de: {np.rad2deg(rate) * 86400:.3f} deg/day -> e/i perpendicular after "
      f"{np.pi / 2 / abs(rate) / 86400:.1f} days")

# %% [markdown]
# ## 2. Uncontrolled drift
#
# The D'Amico & Montenbruck case (a = 6892.945 km, i = 97 deg, a de = 300 m parallel to a di = 1 km),
# numerically propagated with J2 and drag, no manoeuvre. The formation table is computed from the run's
# samples alone (osculating states -> RTN, mean elements -> ROE).

# %%
from sim.jobs.run import run
from sim.record.formation import formation_table
from sim.record.parquet import read_table

free_dir = OUT / "uncontrolled"
run(ROOT / "constellations/scenarios/tandem_x_uncontrolled.toml", free_dir, years=HORIZON_DAYS / 365.25,
    progress=False)
free = formation_table(read_table(free_dir, "samples"), [("TSX", "TDX")], DEFAULT_EARTH, limit_m=150.0)
days = free["t_ns"] / 86400e9
angle = np.unwrap(np.arctan2(free["de_y_m"], free["de_x_m"]))
print(f"de turns at {np.polyfit(days, np.rad2deg(angle), 1)[0]:.3f} deg/day; e/i angle after "
      f"{days.iloc[-1]:.1f} days: {free['ei_angle_deg'].iloc[-1]:.1f} deg; "
      f"min R-N separation {free['rn_sep_m'].min():.1f} m")

fig, ax = plt.subplots(1, 3, figsize=(14, 4))
ax[0].plot(free["de_x_m"], free["de_y_m"], label="a de")
ax[0].plot(free["di_x_m"], free["di_y_m"], "o", label="a di")
ax[0].set(xlabel="x (m)", ylabel="y (m)", title="relative e and i vectors", aspect="equal")
ax[0].legend()
ax[1].plot(days, free["ei_angle_deg"])
ax[1].axhline(90.0, color="grey", ls=":")
ax[1].set(xlabel="days", ylabel="deg", title="e/i angle")
ax[2].plot(days, free["rn_sep_m"], label="orbit minimum")
ax[2].axhline(150.0, color="red", ls="--", label="limit")
ax[2].set(xlabel="days", ylabel="m", title="radial-normal separation")
ax[2].legend()
fig.tight_layout()

# %% [markdown]
# ## 3. Keeping
#
# The `formation` policy: TerraSAR-X held in a +/-250 m ground-track tube (the absolute policy, run on
# the chief), TanDEM-X repeating the chief's burns and holding de, di, da and dlambda in boxes about the
# helix with L1-optimal impulses (OSQP) under the constraint that the radial-normal separation stays
# above 150 m, with 40 mN cold-gas finite burns. Holding de against J2 costs ~ n a |de| |kappa Q| / 2,
# about 1 cm/s per day.

# %%
kept_dir = OUT / "kept"
summary = run(ROOT / "constellations/scenarios/tandem_x.toml", kept_dir, years=HORIZON_DAYS / 365.25,
              progress=False)
pair = summary["formation"]["pairs"][0]
for key in ("min_rn_separation_m", "rms_cross_track_error_m", "rms_along_track_error_m", "dv_per_year_mps",
            "formation_dv_per_year_mps", "de_keeping_estimate_mps_per_day", "n_manoeuvres"):
    print(f"{key:34s} {pair[key]:.4g}")

kept = formation_table(read_table(kept_dir, "samples"), [("TSX", "TDX")], DEFAULT_EARTH, limit_m=150.0)
kdays = kept["t_ns"] / 86400e9
fig, ax = plt.subplots(1, 2, figsize=(10, 4))
ax[0].plot(kept["de_x_m"], kept["de_y_m"], ".", ms=2)
ax[0].set(xlabel="a dex (m)", ylabel="a dey (m)", title="a de, kept")
ax[1].plot(kdays, kept["rn_sep_m"])
ax[1].axhline(150.0, color="red", ls="--")
ax[1].set(xlabel="days", ylabel="m", title="radial-normal separation, kept")
fig.tight_layout()

# %% [markdown]
# ## 4. Replay
#
# The Rerun recording shows, beside the Earth view, the deputy in the chief's RTN frame (the helix),
# the de and di vectors, the separation with its limit, and each manoeuvre in the text log. Open it with
# `rerun out/.../run.rrd`; here it is read back.

# %%
from sim.io.scenario import load_scenario
from sim.record.rerun import read_rrd, write_rrd

scenario = load_scenario(kept_dir / "scenario.toml")
rrd = kept_dir / "run.rrd"
write_rrd(rrd, read_table(kept_dir, "samples"), read_table(kept_dir, "manoeuvres"), read_table(kept_dir, "events"),
          {"epoch_utc": scenario.epoch_utc, "name": scenario.name}, formation=kept)
back = read_rrd(rrd)
helix = back["formation_rtn"]
print(f"{len(helix)} RTN points; |R| <= {helix['r_m'].abs().max():.0f} m, |N| <= {helix['n_m'].abs().max():.0f} m; "
      f"{len(back['text_log'])} log entries")

fig = plt.figure(figsize=(5, 5))
axh = fig.add_subplot(projection="3d")
axh.plot(helix["t_m"], helix["n_m"], helix["r_m"], lw=0.5)
axh.set(xlabel="T (m)", ylabel="N (m)", zlabel="R (m)", title="TDX in the TSX RTN frame")
