"""Monte Carlo sweeps on Dask: the sweep spec (:mod:`.spec`), one task per (sample, policy) with deterministic
keys and seeds (:mod:`.job`), and the result table and plots (:mod:`.table`). Import from here."""

from __future__ import annotations

from sim.jobs.sweep.job import dask_client, format_summary, plan_sweep, run_sweep, sweep_main
from sim.jobs.sweep.spec import DISTRIBUTIONS, bind, draw, parse_varies, parse_vary, run_seed, variant
from sim.jobs.sweep.table import NONDETERMINISTIC, PERCENTILES

__all__ = [
    "DISTRIBUTIONS",
    "NONDETERMINISTIC",
    "PERCENTILES",
    "bind",
    "dask_client",
    "draw",
    "format_summary",
    "parse_varies",
    "parse_vary",
    "plan_sweep",
    "run_seed",
    "run_sweep",
    "sweep_main",
    "variant",
]
