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
# # Absolute versus relative keeping of a 24-satellite Walker shell
#
# The bundled shell is a Walker 53°:24/3/1 constellation at 550 km, with a ±5 % spread of ballistic
# coefficients and small injection errors, under J2 and an exponential atmosphere. We run it under
#
# - **absolute** keeping: every satellite held within ±10 km along-track of its own slot (the slot moves
#   with the J2 secular rates and no drag);
# - **relative** keeping: only the configuration is held (each satellite within ±10 km of its place in
#   the shell's common mode — the shell's mean of all mean elements, moved at its own secular rates); the
#   shell's joint decay is left alone inside an altitude band centred on the nominal altitude (535–565 km),
#   and when the band's floor is reached the shell is raised back to the top (`common_mode = "free"`) or held
#   at the floor (`common_mode = "floor"`); `common_mode = "none"` never raises it.
#
# Budgets are compared **corrected for the change of the orbit** between the start and the end of the
# window (`dv_corrected = dv − (n/2)Δa − ...`, see `sim/record/accounting.py`): the raw Δv of relative keeping
# depends on whether a group raise fell inside the window, the corrected one does not.
#
# `HORIZON_YEARS` sets the simulated span (the test suite runs this notebook on a few days).

# %%
import os
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from sim.core.constants import JULIAN_YEAR_S, EarthModel
from sim.jobs.compare import budgets_at_horizon, compare
from sim.jobs.demo import bundled_scenario
from sim.record.parquet import read_table

HORIZON_YEARS = float(os.environ.get("KEEPSIM_NOTEBOOK_YEARS", "2.0"))
OUT = Path(os.environ.get("KEEPSIM_NOTEBOOK_OUT", tempfile.mkdtemp(prefix="keepsim-avr-")))
POLICIES = ["absolute", "relative", "relative[common_mode=floor]"]
print(f"{HORIZON_YEARS} years, outputs in {OUT}")

# %%
table = compare(bundled_scenario(), POLICIES, OUT, years=HORIZON_YEARS)
cols = ["rank", "policy", "dv_corrected_per_sat_per_year_mps", "dv_per_sat_per_year_mps",
        "drag_dv_per_sat_per_year_mps", "drag_floor_nominal_per_sat_per_year_mps", "mean_altitude_avg_km",
        "manoeuvres_per_sat_per_year", "max_abs_dev_along_track_m", "time_in_box_fraction", "fallback_plans"]
table[cols]

# %% [markdown]
# `compare` ranks the policies on the corrected figure and says in words what it is made of:

# %%
for _, row in table.iterrows():
    print(f"{row['rank']}. {row['policy']}: {row['why']}")

# %% [markdown]
# ## The same runs cut at several horizons
# One run per policy to `HORIZON_YEARS`, cut at 0.5, 1, 2 and 5 years (those inside the run): the raw
# figure of relative keeping jumps where a group raise falls, the corrected one moves only with the
# altitude the shell has flown so far.

# %%
cuts = [h for h in (0.5, 1.0, 2.0, 5.0) if h < HORIZON_YEARS] + [HORIZON_YEARS]
rows = []
for label in table["policy"]:
    for h in cuts:
        b = budgets_at_horizon(OUT / label, h * JULIAN_YEAR_S, EarthModel())
        rows.append({"policy": label, "years": h, "raw_mps_per_sat_yr": b["raw"],
                     "corrected_mps_per_sat_yr": b["corrected"], "mean_altitude_avg_km": b["h_avg_km"]})
horizons = pd.DataFrame(rows)
horizons.pivot(index="years", columns="policy", values="corrected_mps_per_sat_yr")

# %% [markdown]
# ## Cumulative Δv
# Absolute keeping makes up the drag of every satellite as it goes: its Δv tracks the along-track drag
# impulse `drag_dv_mps` (the physical floor of drag make-up). Relative keeping pays only for what differs
# between satellites until the shell reaches the floor of its band.

# %%
fig, ax = plt.subplots(figsize=(8, 4))
for label in table["policy"]:
    s = read_table(OUT / label, "samples")
    g = s.groupby("t_ns")[["dv_cum_mps", "drag_dv_mps"]].mean()
    ax.plot(g.index / 86400e9, g["dv_cum_mps"], label=f"{label}: dv")
ax.plot(g.index / 86400e9, g["drag_dv_mps"], "k:", label="drag impulse (floor)")
ax.set_xlabel("days")
ax.set_ylabel("fleet-mean cumulative dv (m/s)")
ax.legend()
ax.grid(alpha=0.3)

# %% [markdown]
# ## Along-track deviations and the shell's altitude

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 4))
for label in table["policy"]:
    s = read_table(OUT / label, "samples")
    s = s[s["status"] == "active"]
    env = s.groupby("t_ns")["dev_along_track_m"].agg(["min", "max"]) / 1e3
    axes[0].fill_between(env.index / 86400e9, env["min"], env["max"], alpha=0.3, label=label)
    alt = s.groupby("t_ns")["altitude_m"].mean() / 1e3
    axes[1].plot(alt.index / 86400e9, alt, label=label)
axes[0].set_ylabel("along-track deviation envelope (km)")
axes[1].set_ylabel("mean altitude (km)")
for ax in axes:
    ax.set_xlabel("days")
    ax.legend()
    ax.grid(alpha=0.3)

# %% [markdown]
# ## Which strategy wins, and why
#
# Energy decides. A satellite's drag takes orbital energy at the rate of its drag impulse; over a window,
# every policy pays that energy back or leaves the shell lower, and the corrected figure counts what it
# leaves as a debt at its Δv worth `(n/2)Δa`. So the corrected budget of *any* tangential policy is close to
# the drag impulse at the altitude it flew, plus whatever it spends beyond (retrograde burns, corrections
# that cancel):
#
# - **absolute** keeping flies every satellite at its nominal altitude, each making up only its own drag:
#   its corrected budget is the drag at 550 km (≈ the nominal-orbit floor `drag_floor_nominal`).
# - **relative** keeping makes up only the differential part between raises, but the common decay is not
#   free: it is paid at the next group raise, and in the meantime it is counted at its Δv worth. Its
#   corrected budget is the drag at the altitude the shell flew (the band's time average), plus a small
#   overhead. Over the first years the shell descends from the band's centre, flies lower than nominal and
#   meets more drag, so relative costs a few per cent more than absolute; over whole band cycles the two
#   converge. (A full sawtooth through an exponential atmosphere even spends a little less: the shell
#   lingers where the air is thinner, and the cycle-mean density is `ρ(h_mid) x / sinh x` with `x` the
#   band's half-width over the scale height — 0.9 % less for ±15 km at H = 64 km.)
#
# Relative keeping therefore does not save propellant in the long run; what it offers is *when* it is
# spent (few, large group raises instead of continuous make-up) and a configuration held without holding
# each slot. `common_mode = "floor"` flies at the band's floor, where the density is higher: it costs more.
# `common_mode = "none"` spends only the differential Δv, but its corrected budget shows the decay it
# leaves behind.

# %%
pd.read_csv(OUT / "comparison.csv")
