"""``keepsim sweep``: Monte Carlo sweeps of a scenario on Dask distributed.

``N`` samples each draw the ``--vary`` parameters (:mod:`sim.jobs.sweep.spec`) and become a variant of the
scenario, run once per policy with the same parameters and seed. One task per run is submitted to a
Dask cluster (a ``LocalCluster`` of ``--workers`` processes by default, or the scheduler at
``--scheduler``); each task runs the simulation in its worker (in a temporary directory, or under
``DIR/run_dirs/<key>`` with ``--keep-runs``) and returns the run's row (:mod:`sim.jobs.sweep.table`).

Output directory::

    DIR/sweep.json            what the sweep is (scenario, --vary, --seed, --years; its fingerprint)
    DIR/runs/part-<key>.parquet   one row per finished run, written as runs finish (a Parquet dataset)
    DIR/runs.parquet          every row of the sweep, sorted by key
    DIR/summary.json          per policy: P50/P90/P99 of dv per satellite per year, counts
    DIR/dv_distribution.png   the distributions per policy

Robustness: task keys are deterministic (sweep fingerprint + run key), so a task lost with a killed
worker is simply run again elsewhere (Dask reschedules it; ``retries`` covers exceptions); a part is
written by the client as soon as its run finishes (temporary name, atomic rename), so an interrupted
sweep keeps every finished run, and the same command with the same ``--out`` runs only the missing
ones and ends with the same ``runs.parquet`` (every column but ``wall_time_s``) as an uninterrupted
sweep. The same ``--out`` with more ``--samples`` or another policy extends the sweep.

Examples
--------
``keepsim sweep walker.toml --samples 32 --vary spacecraft.ballistic_spread_frac=uniform(0.02,0.1)
--policies absolute,relative --out sweep/ --workers 2``
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
import time
from collections.abc import Iterable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from policies.base import check_plugin_allowed, validate_policy_table
from sim.core.errors import ConfigError, KeepsimError, ScenarioError
from sim.engine import fingerprint
from sim.io.scenario import apply_overrides, load_scenario_text
from sim.jobs.arguments import DEFAULT_POLICIES
from sim.jobs.progress import Progress
from sim.jobs.run import load_run_scenario, run, toml_safe
from sim.jobs.sweep.spec import bind, draw, parse_varies, run_seed, variant
from sim.jobs.sweep.table import (
    finished_keys,
    plot_distribution,
    read_runs,
    remove_unfinished_parts,
    row_schema,
    run_row,
    summarise_sweep,
    write_part,
    write_summary,
)
from sim.jobs.sweep.table import write_table as _write_table


class SweepFailed(KeepsimError):
    """Some runs of a sweep failed; the others are in the tables, and a rerun retries only the failed."""


@dataclass(frozen=True)
class Task:
    """One run of the sweep: ``key`` (``<sample:06d>-<policy>``), its scenario text and its parameters."""

    key: str
    sample: int
    policy: str
    seed: int
    toml: str
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class SweepPlan:
    """A validated sweep: every task, the table schema, the fingerprint of what the sweep is."""

    name: str
    source: str
    samples: int
    policies: tuple[str, ...]
    seed: int
    years: float | None
    vary: tuple[str, ...]
    tasks: tuple[Task, ...]
    param_types: dict
    fingerprint: str

    @property
    def keys(self) -> list[str]:
        return [t.key for t in self.tasks]


def _slug(policy: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", policy)


def run_key(sample: int, policy: str) -> str:
    """``000012-absolute``: the run's key, its part file name and its place in the final table."""
    return f"{sample:06d}-{_slug(policy)}"


def _policies(policies) -> tuple[str, ...]:
    items = policies.split(",") if isinstance(policies, str) else list(policies or ())
    items = [str(p).strip() for p in items]
    if not items or any(not p for p in items):
        raise ConfigError("--policies", f"give a comma-separated list of policies, got {policies!r}")
    if len({_slug(p) for p in items}) != len(items):
        raise ConfigError("--policies", f"policies must differ, got {','.join(items)}")
    return tuple(items)


def _strip_location(message: str) -> str:
    """``file:12: field: message`` -> ``field: message``."""
    return re.sub(r"^.*?:\d+: ", "", message.splitlines()[0])


def _param_type(b) -> str:
    if b.kind in ("int", "bool", "str"):
        return b.kind
    return "str" if any(isinstance(x, str) for x in b.vary.dist.support) else "float"


def _record(b, value):
    return {"int": int, "bool": lambda x: str(x).lower() == "true", "str": str}.get(_param_type(b), float)(value)


def plan_sweep(scenario: str | Path, samples: int, vary=None, policies=DEFAULT_POLICIES, seed: int = 0,
               years: float | None = None) -> SweepPlan:
    """Validate everything a sweep needs and build its tasks (no simulation runs).

    Every sample's variant is loaded and validated here, so a bad draw is reported before any work, as a
    one-line :class:`sim.core.errors.ConfigError` naming the option.
    """
    import tomli_w

    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError("--samples", f"must be an integer >= 1, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("--seed", f"must be an integer >= 0, got {seed!r}")
    pols = _policies(policies)
    varies = parse_varies(vary)
    base = load_run_scenario(scenario, years=years)
    for p in pols:
        try:
            apply_overrides(base, policy=p, validate_policy=validate_policy_table)
        except ScenarioError as exc:
            raise ConfigError("--policies", f"{p}: {_strip_location(str(exc))}") from None
    resolved = base.resolved_dict()
    bound = [bind(v, resolved) for v in varies]
    base_dir = Path(scenario).resolve().parent
    tasks = []
    for i in range(samples):
        values = draw(bound, seed, i)
        d = variant(resolved, bound, values)
        d["scenario"]["seed"] = run_seed(seed, i)

        text = tomli_w.dumps(toml_safe(d))
        try:
            load_scenario_text(text, f"sample-{i}.toml", validate_policy=validate_policy_table, base_dir=base_dir)
        except ScenarioError as exc:
            drawn = ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items())
            raise ConfigError("--vary", f"sample {i} ({drawn}): {_strip_location(str(exc))}") from None
        params = {b.vary.column: _record(b, values[b.vary.key]) for b in bound}
        for p in pols:
            tasks.append(Task(run_key(i, p), i, p, d["scenario"]["seed"], text, params))
    fp = fingerprint({"scenario": resolved, "vary": [v.text for v in varies], "seed": seed})
    return SweepPlan(name=base.name, source=str(scenario), samples=samples, policies=pols, seed=seed, years=years,
                vary=tuple(v.text for v in varies), tasks=tuple(sorted(tasks, key=lambda t: t.key)),
                param_types={b.vary.column: _param_type(b) for b in bound}, fingerprint=fp)


# -- the task each worker runs -----------------------------------------------------------------------------
def run_task(task: Task, keep_dir: str | None = None, allow_plugin: bool = False) -> dict:
    """Run one variant in this process and return its row (runs in the Dask workers); ``allow_plugin``: the
    user passed ``--allow-plugin`` (a ``module:Class`` policy is imported in the worker).

    The run directory is a temporary one, deleted once the row is extracted, unless ``keep_dir`` is given
    (then it is emptied first: a rerun after a killed worker starts clean).
    """
    import shutil
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix=f"keepsim-sweep-{task.key}-"))
    try:
        path = tmp / "scenario.toml"
        path.write_text(task.toml)
        run_dir = Path(keep_dir) if keep_dir else tmp / "run"
        if keep_dir and run_dir.exists():
            shutil.rmtree(run_dir)
        scenario = load_run_scenario(path, policy=task.policy)
        fidelity = str(getattr(scenario.force_model, "fidelity", None) or "numerical")
        # the scenario is loaded (and its policy validated) once, here
        summary = run(scenario, run_dir, progress=False, allow_plugin=allow_plugin)
        return run_row(summary, run_dir, key=task.key, sample=task.sample, policy=task.policy, seed=task.seed,
                       fidelity=fidelity, params=task.params)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# -- the client side -----------------------------------------------------------------------------------------
def _local_cluster(local_cluster, workers: int):
    """A LocalCluster with no dashboard, on the loopback interface only.

    ``dashboard_address=None`` alone is not enough in distributed 2026.11: the scheduler still starts its HTTP
    server on the default port 8787 (the status routes, with the Bokeh dashboard off) on the host's
    address. So the scheduler's HTTP routes are emptied, its HTTP server is put on a random loopback port, and
    the scheduler and workers listen on 127.0.0.1.
    """
    import dask

    with dask.config.set({"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}):
        return local_cluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                             dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                             worker_dashboard_address=None, silence_logs=logging.ERROR)


@contextmanager
def dask_client(scheduler: str | None = None, workers: int = 2, connect_timeout_s: float = 30.0):
    """A ``dask.distributed.Client``: on a new ``LocalCluster`` of ``workers`` single-threaded processes, or
    connected to ``scheduler`` (``tcp://host:port``); closed (and the cluster shut down) on exit."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=f"{connect_timeout_s}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError("--scheduler", f"cannot connect to {scheduler!r}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=connect_timeout_s)
        except TimeoutError:
            client.close()
            raise ConfigError("--scheduler",
                              f"{scheduler}: no worker connected within {connect_timeout_s:g} s") from None
        try:
            yield client
        finally:
            client.close()
        return
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError("--workers", f"must be an integer >= 1, got {workers!r}")
    cluster = _local_cluster(LocalCluster, workers)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _prepare_out(out: Path, plan: SweepPlan) -> None:
    meta_path = out / "sweep.json"
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text())
        except (OSError, ValueError):
            old = {}
        if old.get("fingerprint") != plan.fingerprint:
            raise ConfigError("--out", f"{out} holds another sweep (its scenario, --vary, --seed or --years "
                                       "differ); choose another --out")
    elif out.exists() and any(out.iterdir()):
        raise ConfigError("--out", f"{out} exists and is not a sweep directory (no sweep.json); choose another")
    (out / "runs").mkdir(parents=True, exist_ok=True)
    remove_unfinished_parts(out / "runs")
    meta = {"fingerprint": plan.fingerprint, "scenario": plan.source, "name": plan.name, "vary": list(plan.vary),
            "seed": plan.seed, "years": plan.years, "samples": plan.samples, "policies": list(plan.policies)}

    write_summary(meta, meta_path)


def _execute(client, plan: SweepPlan, todo: list[Task], out: Path, keep_runs: bool, retries: int,
             progress: bool, allow_plugin: bool) -> list[tuple[str, str]]:
    """Submit ``todo``, write each row as its run finishes; returns the failures ``(key, message)``."""
    from distributed import as_completed

    schema = row_schema(plan.param_types)
    runs_dir = out / "runs"
    futures = {}
    for t in todo:
        keep = str((out / "run_dirs" / t.key).resolve()) if keep_runs else None
        fut = client.submit(run_task, t, keep, allow_plugin, key=f"keepsim-sweep-{plan.fingerprint[:12]}-{t.key}",
                            retries=retries, pure=False)
        futures[fut] = t

    failures = []
    with Progress(len(todo), "keepsim sweep", unit="runs", enabled=None if progress else False) as bar:
        for fut in as_completed(list(futures)):
            t = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - one failed run must not lose the others
                failures.append((t.key, f"{type(exc).__name__}: {exc}"))
                if progress:
                    bar.write(f"keepsim sweep: {t.key} FAILED: {type(exc).__name__}: {exc}")
                bar.update(1)
                continue
            finally:
                fut.release()
            write_part(runs_dir, row, schema)
            bar.set_postfix(f"{t.key}: {row['dv_per_sat_per_year_mps']:.3f} m/s per sat per year")
            bar.update(1)
    return failures


def run_sweep(scenario: str | Path, samples: int, vary: Iterable[str] | Mapping[str, str] | None = None,
              policies: Iterable[str] | str = DEFAULT_POLICIES, out: str | Path = "sweep",
              scheduler: str | None = None, workers: int = 2, seed: int = 0, years: float | None = None, *,
              keep_runs: bool = False, retries: int = 2, progress: bool = False, allow_plugin: bool = False):
    """Run (or finish) a Monte Carlo sweep; returns the runs table (``DIR/runs.parquet``) as a DataFrame.

    Parameters
    ----------
    scenario : scenario TOML file.
    samples : number of samples N; N x len(policies) runs.
    vary : ``["KEY=DIST", ...]`` or ``{KEY: DIST}`` (:mod:`sim.jobs.sweep.spec`).
    policies : policy kinds, a list or ``"absolute,relative"``.
    out : output directory (see the module docstring); an existing sweep there is continued.
    scheduler : address of a running Dask scheduler; None: a LocalCluster of ``workers`` processes.
    seed : sweep seed; the draws and run seeds derive from it and the sample index.
    years : override of the scenario duration, Julian years.
    keep_runs : keep every run directory under ``DIR/run_dirs/<key>`` (needs a file system shared with
        the workers).
    retries : times Dask reruns a task that raised.
    progress : a progress bar of the finished runs on stderr when it is a terminal (failures are
        printed either way).
    allow_plugin : a ``module:Class`` policy may run (it is code: the workers import it); refused before
        any run otherwise.

    Raises
    ------
    ConfigError, ScenarioError
        bad options or scenario (before any run).
    SweepFailed
        after the others finished and the tables were written, if some runs failed.
    """

    t0 = time.perf_counter()
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ConfigError("--retries", f"must be an integer >= 0, got {retries!r}")
    for kind in _policies(policies):  # refused before anything is loaded or imported
        check_plugin_allowed(kind, allow_plugin, "--policies")
    plan = plan_sweep(scenario, samples, vary, policies, seed, years)
    out = Path(out)
    _prepare_out(out, plan)
    have = finished_keys(out / "runs")
    todo = [t for t in plan.tasks if t.key not in have]
    failures = []
    if todo:
        with dask_client(scheduler, workers) as client:
            failures = _execute(client, plan, todo, out, keep_runs, retries, progress, allow_plugin)
    table = read_runs(out / "runs", plan.keys, row_schema(plan.param_types))
    _write_table(table, out / "runs.parquet")
    df = table.to_pandas()
    wall = time.perf_counter() - t0
    meta = {"scenario": plan.name, "source": plan.source, "samples": plan.samples, "policies_run": list(plan.policies),
            "seed": plan.seed, "years": plan.years, "vary": list(plan.vary), "n_runs": len(plan.tasks),
            "n_finished": int(len(df)), "n_run_now": len(todo) - len(failures), "n_failed": len(failures),
            "wall_time_s": wall, "run_wall_time_s_total": float(df["wall_time_s"].sum()) if len(df) else 0.0}
    write_summary(summarise_sweep(df, list(plan.policies), meta), out / "summary.json")
    if len(df):
        plot_distribution(df, list(plan.policies), out / "dv_distribution.png",
                          title=f"{plan.name}: {plan.samples} samples")
    if failures:
        first = failures[0]
        raise SweepFailed(f"{len(failures)} of {len(plan.tasks)} runs failed (first: {first[0]}: {first[1]}); "
                          f"the finished runs are in {out}; rerun the same command to retry the failed ones")
    return df


# -- command line -------------------------------------------------------------------------------------------
def format_summary(doc: dict) -> str:
    """The lines ``keepsim sweep`` prints: the percentiles per policy and the paired differences."""
    lines = [f"{doc['scenario']}: {doc['samples']} samples x {len(doc['policies_run'])} policies = "
             f"{doc['n_runs']} runs ({doc['n_run_now']} run now, {doc['n_failed']} failed), "
             f"wall {doc['wall_time_s']:.1f} s",
             f"{'policy':<14}{'runs':>6}{'P50':>9}{'P90':>9}{'P99':>9}   dv per satellite per year (m/s)"]
    for pol, s in doc["policies"].items():
        d = s["dv_per_sat_per_year_mps"]
        cells = "".join(f"{'' if d[k] is None else format(d[k], '.3f'):>9}" for k in ("p50", "p90", "p99"))
        lines.append(f"{pol:<14}{s['n_runs']:>6}{cells}")
    for name, s in (doc.get("paired") or {}).items():
        d = s["dv_per_sat_per_year_mps"]
        if d["p50"] is not None:
            lines.append(f"paired {name}: P50 {d['p50']:.3f}, P90 {d['p90']:.3f}, P99 {d['p99']:.3f} m/s "
                         f"({s['n_samples']} samples)")
    return "\n".join(lines)


def sweep_main(args: argparse.Namespace) -> int:
    """``keepsim sweep ...``: run the sweep, print the summary; 0 on success, 1 if some runs failed."""
    try:
        run_sweep(args.scenario, args.samples, args.vary, args.policies, args.out, scheduler=args.scheduler,
                  workers=args.workers, seed=args.seed, years=args.years, keep_runs=args.keep_runs,
                  retries=args.retries, progress=True, allow_plugin=args.allow_plugin)
        rc = 0
    except SweepFailed as exc:
        print(f"keepsim sweep: {exc}", file=sys.stderr)
        rc = 1
    doc = json.loads((Path(args.out) / "summary.json").read_text())
    print(format_summary(doc))
    print(f"wrote {Path(args.out) / 'runs.parquet'}, {Path(args.out) / 'summary.json'}, "
          f"{Path(args.out) / 'dv_distribution.png'}")
    return rc
