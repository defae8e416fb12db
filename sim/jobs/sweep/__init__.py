"""sim.jobs.sweep."""

from __future__ import annotations

from sim.jobs.sweep.job import add_sweep_arguments, dask_client, format_summary, plan_sweep, run_sweep
from sim.jobs.sweep.spec import DISTRIBUTIONS, bind, draw, parse_varies, parse_vary, run_seed, variant
from sim.jobs.sweep.table import NONDETERMINISTIC, PERCENTILES

__all__ = [
    "DISTRIBUTIONS",
    "NONDETERMINISTIC",
    "PERCENTILES",
    "add_sweep_arguments",
    "bind",
    "dask_client",
    "draw",
    "format_summary",
    "parse_varies",
    "parse_vary",
    "plan_sweep",
    "run_seed",
    "run_sweep",
    "variant",
]
