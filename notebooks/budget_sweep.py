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
# # Station-keeping budget: a Monte Carlo sweep
#
# How much dv does a 24-satellite Walker shell (53 deg, 24/3/1 at 550 km) need per satellite per year,
# and how uncertain is that figure? We draw the uncertain inputs of the bundled scenario, run every
# sample once with *absolute* keeping (each satellite held in its own slot) and once with *relative*
# keeping (only the spacing between satellites held), with the same draws and the same seed, on a
# local Dask cluster, and look at the distributions.
#
# Drawn per sample:
#
# | key | distribution | what it is |
# |---|---|---|
# | `spacecraft.ballistic_spread_frac` | uniform(0.02, 0.10) | half-width of the spread of C_D A / m |
# | `spacecraft.injection_sigma_a_m` | uniform(5, 50) | 1-sigma injection error of the semi-major axis |
# | `execution_errors.magnitude_sigma_frac` | uniform(0, 0.05) | relative 1-sigma error of each burn |
# | `force_model.rho0_kgpm3` | loguniform(4e-13, 1.2e-12) | density at 500 km: the solar-activity level |
#
# The bundled scenario uses an exponential atmosphere, so the solar-activity level enters through the
# base density (roughly the span between low and high activity at 500 km); with NRLMSIS use
# `solar_level_sfu` or `solar_cycle_phase` instead. `KEEPSIM_NOTEBOOK_DAYS` and
# `KEEPSIM_NOTEBOOK_SAMPLES` shorten the sweep (the tests run it for a few days).

# %%
import json
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import constellations
from sim.jobs.sweep import format_summary, run_sweep

DAYS = float(os.environ.get("KEEPSIM_NOTEBOOK_DAYS", "60"))
SAMPLES = int(os.environ.get("KEEPSIM_NOTEBOOK_SAMPLES", "16"))
OUT = Path(os.environ.get("KEEPSIM_NOTEBOOK_OUT", "out")) / f"budget_sweep_{DAYS:g}d_{SAMPLES}"
SCENARIO = Path(constellations.__file__).resolve().parent / "scenarios" / "walker_24_550.toml"
VARY = {
    "spacecraft.ballistic_spread_frac": "uniform(0.02,0.10)",
    "spacecraft.injection_sigma_a_m": "uniform(5,50)",
    "execution_errors.magnitude_sigma_frac": "uniform(0,0.05)",
    "force_model.rho0_kgpm3": "loguniform(4e-13,1.2e-12)",
}
POLICIES = ["absolute", "relative"]

# %% [markdown]
# ## The sweep
# One Dask task per (sample, policy). Rerunning this cell with the same `OUT` reuses every finished run.

# %%
df = run_sweep(SCENARIO, SAMPLES, VARY, POLICIES, OUT, workers=2, seed=2026, years=DAYS / 365.25)
summary = json.loads((OUT / "summary.json").read_text())
print(format_summary(summary))
df[["key", "seed", "dv_per_sat_per_year_mps", "dv_sat_p90_mps", "n_manoeuvres", "n_sats_out_of_box"]
   + [c for c in df if c.startswith("param.")]]

# %% [markdown]
# ## Distributions per policy
# Left: the fleet-mean dv per satellite per year of every run. Right: every satellite of every run. Absolute
# keeping pays the drag make-up of every satellite (its floor is the along-track drag impulse); relative
# keeping pays only for the *differences* between satellites (ballistic spread, injection errors), so its
# budget is smaller and more skewed: most satellites need little, the ones at the edges of the spread need more.

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
for j, pol in enumerate(POLICIES):
    g = df[df["policy"] == pol]
    years = g["duration_days"].to_numpy() / 365.25
    pooled = np.concatenate([np.asarray(v) / y for v, y in zip(g["sat_dv_mps"], years, strict=True)])
    ax1.hist(g["dv_per_sat_per_year_mps"], bins=12, alpha=0.6, color=f"C{j}", label=pol)
    ax2.hist(pooled, bins=30, alpha=0.6, color=f"C{j}", label=pol)
    p = summary["policies"][pol]["dv_per_sat_per_year_mps"]
    for q, ls in (("p50", ":"), ("p90", "--"), ("p99", "-.")):
        ax1.axvline(p[q], color=f"C{j}", ls=ls, lw=1)
ax1.set_xlabel("fleet-mean dv per satellite per year (m/s)")
ax1.set_ylabel("runs")
ax2.set_xlabel("dv per satellite per year (m/s)")
ax2.set_ylabel("satellites")
ax1.legend()
ax2.legend()
fig.tight_layout()

# %% [markdown]
# ## Paired comparison and sensitivities
# Both policies of a sample saw the same draws and seed, so their difference is a paired one. The
# scatter plots show what drives each budget: the density (solar activity) sets the drag make-up that
# absolute keeping pays in full, and also how fast differential drag (density times ballistic spread)
# opens the spacing that relative keeping corrects, and how soon the whole group reaches the floor of
# its altitude band and has to be raised.

# %%
wide = df.pivot(index="sample", columns="policy", values="dv_per_sat_per_year_mps")
params = df[df["policy"] == POLICIES[0]].set_index("sample")
fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
axes[0].scatter(wide["absolute"], wide["relative"])
axes[0].set_xlabel("absolute (m/s/yr)")
axes[0].set_ylabel("relative (m/s/yr)")
axes[0].set_title("same sample, both policies", fontsize=9)
for ax, key in zip(axes[1:], ("force_model.rho0_kgpm3", "spacecraft.ballistic_spread_frac"), strict=True):
    for j, pol in enumerate(POLICIES):
        ax.scatter(params[f"param.{key}"], wide[pol], color=f"C{j}", label=pol, s=14)
    ax.set_xlabel(key)
    ax.set_ylabel("dv per sat per year (m/s)")
    ax.legend(fontsize=8)
fig.tight_layout()
print("paired relative - absolute:", summary["paired"]["relative-absolute"]["dv_per_sat_per_year_mps"])
