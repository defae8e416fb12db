"""``keepsim compare``: the same scenario and seed under several policies, side by side.

Runs each policy (in parallel processes, one per policy up to the number of cores), each into
``DIR/<policy>/`` (a normal run directory), then writes:

- ``DIR/comparison.csv``: one row per policy, ranked (``rank``, 1 = cheapest) on the dv per satellite per
  year corrected for the change of the orbit between start and end (``dv_corrected_per_sat_per_year_mps``,
  see :mod:`sim.record.summary`; the raw figure depends on where the window ends), with ``why`` saying in
  words what the figure is made of (:func:`rank_and_explain`); also the raw dv (mean, P50, P90, max), the
  number of fallback plans (``fallback_plans``), for a policy with a band the rate over its complete band
  cycles (``dv_per_sat_per_year_over_band_cycles_mps``, NaN without one), manoeuvres per satellite per
  year, propellant used per satellite, the flown drag dv and the nominal-orbit drag floor per satellite per
  year, the time-averaged and final mean altitude, the maximum and 99th percentile absolute along-track
  deviation after acquisition, the mean time-in-box fraction, re-entries;
- ``DIR/cumulative_dv.png``: fleet-mean cumulative dv against time per policy;
- ``DIR/deviation_envelopes.png``: the range (smallest to largest) of the along-track deviation over the
  active satellites, one band per policy (written when a policy tracks it);
- ``DIR/dv_per_satellite.png``: corrected dv per satellite per year, per policy.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from policies.base import REGISTRY, check_plugin_allowed
from sim.core.constants import JULIAN_YEAR_S
from sim.core.errors import KeepsimError
from sim.jobs.outpaths import check_output_dir
from sim.jobs.progress import Progress
from sim.jobs.run import run
from sim.record.parquet import read_table
from sim.record.summary import orbit_change


def parse_policy_spec(spec: str) -> tuple[str, str, dict]:
    """``"relative[common_mode=floor]"`` -> ``("relative_floor", "relative", {"common_mode": "floor"})``.

    Values are TOML literals (``10.0``, ``"floor"`` or a bare word, ``[530.0, 560.0]``).
    """
    import tomllib

    spec = spec.strip()
    if "[" not in spec:
        return spec.replace(":", "_"), spec, {}
    if not spec.endswith("]"):
        raise KeepsimError(f"--policies: {spec!r}: expected NAME[key=value;key=value]")
    name, _, body = spec[:-1].partition("[")
    overrides = {}
    for item in filter(None, (x.strip() for x in body.split(";"))):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise KeepsimError(f"--policies: {spec!r}: expected key=value, got {item!r}")
        try:
            overrides[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            overrides[key.strip()] = value.strip()
    label = name + "_" + "_".join(str(v).replace(".", "p") for v in overrides.values())
    return label, name, overrides


def _variant_file(scenario: Path, out: Path, label: str, kind: str, overrides: dict) -> Path:
    """A copy of the scenario with ``[policy] kind`` and the policy sub-table overridden."""
    import tomllib

    import tomli_w

    data = tomllib.loads(scenario.read_text())
    data.setdefault("policy", {})["kind"] = kind
    data["policy"].setdefault(kind, {}).update(overrides)
    path = out / f"{label}.toml"
    # keep relative paths working: the variant lives in another directory
    for section, key in (("force_model", "solar_activity_file"), ("screening", "catalog_file")):
        val = data.get(section, {}).get(key)
        if isinstance(val, str) and not Path(val).is_absolute():
            data[section][key] = str((scenario.parent / val).resolve())
    path.write_text(tomli_w.dumps(data))
    return path


def _run_one(args: tuple) -> dict:
    scenario, out, years, policy, seed, allow_plugin = args

    return run(scenario, out, years=years, policy=policy, seed=seed, progress=False, allow_plugin=allow_plugin)


def _after_acquisition(samples: pd.DataFrame, col: str, box: float | None) -> np.ndarray:
    """|deviation| after each satellite first enters its box (all samples if no box)."""
    out = []
    for _sid, g in samples.groupby("sat_id", sort=False):
        v = g[col].to_numpy()
        if box is not None:
            inside = np.abs(v) <= box * (1 + 1e-9)
            if not inside.any():
                continue
            v = v[int(np.argmax(inside)):]
        out.append(np.abs(v))
    return np.concatenate(out) if out else np.array([np.nan])


def _nan_stat(stat, values: np.ndarray, *args) -> float:
    """``stat`` over the finite ``values`` (NaN, and no warning, when there are none: a policy that does not
    track the along-track deviation)."""
    return float(stat(values, *args)) if np.isfinite(values).any() else float("nan")


def comparison_row(policy: str, run_dir: Path, summary: dict) -> dict:
    """One row of ``comparison.csv`` from a finished run directory."""

    years = summary["duration_days"] * 86400.0 / JULIAN_YEAR_S
    sats = summary["satellites"]
    n = len(sats)
    dv = np.array([s["dv_total_mps"] for s in sats]) / years
    samples = read_table(run_dir, "samples")
    box = None
    tib = [s["time_in_box_fraction"] for s in sats if s.get("time_in_box_fraction") is not None]
    dev = np.array([np.nan])
    if "dev_along_track_m" in samples:
        box = summary.get("boxes", {}).get("along_track_m")
        dev = _after_acquisition(samples[samples["status"] == "active"], "dev_along_track_m", box)
    return {
        "policy": policy,
        "satellites": n,
        "years": years,
        "dv_per_sat_per_year_mps": float(np.mean(dv)),
        "dv_per_sat_per_year_p50_mps": float(np.percentile(dv, 50)),
        "dv_per_sat_per_year_p90_mps": float(np.percentile(dv, 90)),
        "dv_per_sat_per_year_max_mps": float(np.max(dv)),
        "dv_corrected_per_sat_per_year_mps": float(np.mean([s.get("dv_corrected_mps", s["dv_total_mps"])
                                                            for s in sats])) / years,
        "fallback_plans": int(summary["totals"].get("n_fallback_plans", 0)),
        "dv_per_sat_per_year_over_band_cycles_mps": _band_cycle_rate(summary),
        "manoeuvres_per_sat_per_year": summary["totals"]["n_manoeuvres"] / n / years,
        "propellant_per_sat_kg": float(np.mean([s["propellant_used_kg"] for s in sats])),
        "drag_dv_per_sat_per_year_mps": float(np.mean([s["drag_dv_mps"] for s in sats])) / years,
        "drag_floor_nominal_per_sat_per_year_mps": _mean_of(sats, "drag_floor_nominal_mps") / years,
        "mean_altitude_avg_km": _mean_of(sats, "mean_altitude_avg_km"),
        "mean_altitude_end_km": _mean_of(sats, "mean_altitude_end_km"),
        "max_abs_dev_along_track_m": _nan_stat(np.nanmax, dev),
        "p99_abs_dev_along_track_m": _nan_stat(np.nanpercentile, dev, 99),
        "along_track_box_m": box,
        "time_in_box_fraction": float(np.mean(tib)) if tib else None,
        "reentered": int(summary["totals"].get("n_reentered", 0)),
        "propellant_exhausted": int(summary["totals"].get("n_propellant_exhausted", 0)),
    }


def _band_cycle_rate(summary: dict) -> float:
    """The satellite-weighted long-run rate over whole band cycles of a policy with a band
    (``relative_common_mode`` in summary.json, :func:`policies.keeping.band_cycles`); NaN without a complete
    cycle or a band."""
    shells = [v for v in (summary.get("relative_common_mode") or {}).values()
              if v.get("dv_per_sat_per_year_over_band_cycles_mps") is not None]
    if not shells:
        return float("nan")
    n = np.array([v["satellites"] for v in shells], dtype=float)
    rate = np.array([v["dv_per_sat_per_year_over_band_cycles_mps"] for v in shells], dtype=float)
    return float(np.sum(n * rate) / np.sum(n))


def _mean_of(sats: list[dict], key: str) -> float:
    """Mean of a per-satellite summary figure over the satellites that have it (NaN if none)."""
    vals = [s[key] for s in sats if s.get(key) is not None and np.isfinite(s[key])]
    return float(np.mean(vals)) if vals else float("nan")


def budgets_at_horizon(run_dir: Path, horizon_s: float, earth) -> dict:
    """Fleet-mean budgets per satellite per year of a run cut at ``horizon_s`` (its samples up to then).

    ``raw``: the cumulative dv at the cut; ``corrected``: raw minus the Δv worth of the change of the orbit from
    the start to the cut (:func:`sim.record.summary.orbit_change`), the figure that does not jump where a burn
    falls; ``h_avg_km``, ``h_end_km``: the time-averaged and the final mean altitude. Cutting one long run at
    several horizons shows which figures depend on where a window ends.
    """

    s = read_table(Path(run_dir), "samples")
    s = s[s["t_ns"] <= int(round(horizon_s * 1e9))]
    ids = list(dict.fromkeys(s["sat_id"]))
    raw = s.sort_values("t_ns", kind="stable").groupby("sat_id", sort=False)["dv_cum_mps"].last().loc[ids].to_numpy()
    change = orbit_change(s, ids, earth)
    years = horizon_s / JULIAN_YEAR_S
    return {"raw": float(raw.mean()) / years,
            "corrected": float((raw - change["dv_orbit_change_mps"].to_numpy()).mean()) / years,
            "h_avg_km": float(change["mean_altitude_avg_km"].mean()),
            "h_end_km": float(change["mean_altitude_end_km"].mean())}


def rank_and_explain(table: pd.DataFrame) -> pd.DataFrame:
    """Rank the policies on the corrected budget (1 = cheapest) and say in words why.

    The corrected figure ``dv_corrected_per_sat_per_year_mps`` does not depend on where the run window ends
    (:mod:`sim.record.accounting`). ``why`` splits it into what the policy must pay — the drag make-up at
    the altitude it flew — and what it pays beyond: ``drag`` is the flown drag impulse per year (the floor of
    any tangential policy at that altitude), ``floor`` the drag impulse of the nominal orbit (independent of
    the run), so ``corrected / floor`` is the price of the policy's altitude choice plus its keeping
    overhead, and ``corrected - drag`` the overhead alone (positive: out-of-plane or e corrections,
    retrograde burns, stored energy spent; negative: energy taken from the orbit, i.e. the shell ended
    lower than the policy's own altitude keeping would hold).
    """
    out = table.copy()
    corrected = out["dv_corrected_per_sat_per_year_mps"].to_numpy(dtype=float)
    out.insert(1, "rank", pd.Series(corrected).rank(method="min").astype(int).to_numpy())
    best = float(np.nanmin(corrected)) if np.any(np.isfinite(corrected)) else float("nan")
    why = []
    for _, row in out.iterrows():
        c, drag = row["dv_corrected_per_sat_per_year_mps"], row["drag_dv_per_sat_per_year_mps"]
        floor, h_avg = row["drag_floor_nominal_per_sat_per_year_mps"], row["mean_altitude_avg_km"]
        parts = [f"{c:.3f} m/s/sat/yr corrected"]
        if np.isfinite(best) and c > best:
            parts[0] += f" ({c / best:.2f}x the cheapest)" if best > 0 else f" (+{c - best:.3f} m/s)"
        if np.isfinite(floor) and floor > 0:
            parts.append(f"{c / floor:.2f}x the nominal-orbit drag floor {floor:.3f}")
        if np.isfinite(h_avg):
            parts.append(f"flew {h_avg:.1f} km on average")
        parts.append(f"overhead beyond its own drag {c - drag:+.3f} m/s/sat/yr")
        if row["fallback_plans"]:
            parts.append(f"{int(row['fallback_plans'])} fallback plans")
        why.append("; ".join(parts))
    out["why"] = why
    return out.sort_values("rank", kind="stable").reset_index(drop=True)


#: Figure size (in) and resolution of the comparison PNGs.
PLOT_SIZE_IN, PLOT_DPI = (9.0, 4.8), 120


def _legend_outside(ax) -> None:
    """The legend to the right of the axes, where it covers no data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False, fontsize=9)


def _time_axes(ax, title: str, ylabel: str) -> None:
    """Title, labels, day ticks, grid and legend of a plot against time since the epoch."""
    from matplotlib.ticker import MaxNLocator

    ax.set_title(title)
    ax.set_xlabel("time since epoch (days)")
    ax.set_ylabel(ylabel)
    ax.xaxis.set_major_locator(MaxNLocator(10))
    ax.grid(alpha=0.3)
    _legend_outside(ax)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=PLOT_DPI)
    plt.close(fig)
    return path


def plot_comparison(out: Path, runs: dict[str, Path]) -> list[Path]:
    """The comparison plots (PNG), each with a title, axis labels with units and the legend beside the axes.

    - ``cumulative_dv.png``: fleet-mean cumulative delta-v against time, one line per policy;
    - ``deviation_envelopes.png``: the band between the smallest and the largest along-track deviation of
      the active satellites at each time, one band per policy (only policies that track it; the file is
      not written when none does);
    - ``dv_per_satellite.png``: corrected delta-v per satellite per year, satellites named on the x axis.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    samples = {policy: read_table(d, "samples") for policy, d in runs.items()}
    paths = []
    fig, ax = plt.subplots(figsize=PLOT_SIZE_IN)
    for policy, s in samples.items():
        g = s.groupby("t_ns")["dv_cum_mps"].mean()
        ax.plot(g.index / 86400e9, g.to_numpy(), label=policy, lw=1.6)
    _time_axes(ax, "Fleet-mean cumulative delta-v, as flown", "cumulative delta-v per satellite (m/s)")
    paths.append(_save(fig, out / "cumulative_dv.png"))

    tracked = {p: s for p, s in samples.items() if "dev_along_track_m" in s}
    if tracked:
        fig, ax = plt.subplots(figsize=PLOT_SIZE_IN)
        for policy, s in tracked.items():
            g = s[s["status"] == "active"].groupby("t_ns")["dev_along_track_m"]
            t = g.min().index / 86400e9
            lo, hi = g.min().to_numpy() / 1e3, g.max().to_numpy() / 1e3
            band = ax.fill_between(t, lo, hi, alpha=0.25, label=f"{policy}: smallest to largest")
            colour = band.get_facecolor()[0][:3]
            ax.plot(t, hi, color=colour, lw=0.9)
            ax.plot(t, lo, color=colour, lw=0.9)
        ax.axhline(0.0, color="0.3", lw=0.8)
        _time_axes(ax, "Along-track deviation of the active satellites: the range over the fleet",
                   "along-track deviation (km)")
        paths.append(_save(fig, out / "deviation_envelopes.png"))

    docs = {policy: json.loads((d / "summary.json").read_text()) for policy, d in runs.items()}
    names = [s["id"] for s in next(iter(docs.values()))["satellites"]] if docs else []
    wide = float(np.clip(0.1 * len(names) * max(len(runs), 1) + 4.0, PLOT_SIZE_IN[0], 16.0))
    fig, ax = plt.subplots(figsize=(wide, PLOT_SIZE_IN[1]))
    width = 0.8 / max(len(runs), 1)
    for k, (policy, doc) in enumerate(docs.items()):
        years = doc["duration_days"] * 86400.0 / JULIAN_YEAR_S
        by_id = {s["id"]: s.get("dv_corrected_mps", s["dv_total_mps"]) / years for s in doc["satellites"]}
        dv = [by_id.get(n, np.nan) for n in names]
        ax.bar(np.arange(len(names)) + (k - (len(runs) - 1) / 2) * width, dv, width=width, label=policy)
    ax.set_xticks(np.arange(len(names)), names, rotation=60, ha="right", fontsize=9)
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.set_title("Delta-v per satellite per year, corrected for the change of its orbit between start and end")
    ax.set_xlabel("satellite")
    ax.set_ylabel("corrected delta-v per year (m/s)")
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.grid(alpha=0.3, axis="y")
    _legend_outside(ax)
    paths.append(_save(fig, out / "dv_per_satellite.png"))
    return paths


def compare(scenario: str | Path, policies: list[str], out: str | Path, years: float | None = None,
            seed: int | None = None, workers: int | None = None, progress: bool | None = False,
            allow_plugin: bool = False) -> pd.DataFrame:
    """Run ``scenario`` under each policy (same seed) and write the comparison table and plots;
    ``progress``: a bar of the finished runs on stderr (None: when stderr is a terminal); ``allow_plugin``: a
    ``module:Class`` policy may be imported (it is code; see ``keepsim run --allow-plugin``)."""

    if not policies:
        raise KeepsimError("--policies: give at least one policy, e.g. absolute,relative")
    out = check_output_dir(out, "--out")
    specs = [parse_policy_spec(p) for p in policies]
    jobs = []
    for label, kind, _overrides in specs:
        if kind not in REGISTRY and ":" not in kind:
            raise KeepsimError(f"--policies: unknown policy {kind!r} (built-in: {', '.join(sorted(REGISTRY))})")
        check_plugin_allowed(kind, allow_plugin, "--policies")  # refused before any run starts
        check_output_dir(out / label, "--out")
    out.mkdir(parents=True, exist_ok=True)
    for label, kind, overrides in specs:
        src = _variant_file(Path(scenario), out, label, kind, overrides) if overrides else Path(scenario)
        jobs.append((str(src), str(out / label), years, kind, seed, allow_plugin))
    policies = [label for label, _k, _o in specs]
    n_workers = workers or min(len(jobs), os.cpu_count() or 1)

    summaries: list = [None] * len(jobs)
    with Progress(len(jobs), "keepsim compare", unit="runs", enabled=progress) as bar:
        if n_workers > 1 and len(jobs) > 1:
            from concurrent.futures import as_completed

            # spawn, not fork: a forked child of a process with running threads (a Rerun recording stream, a
            # JVM, heyoka's thread pool) can inherit a held lock and wait on it for ever
            with ProcessPoolExecutor(max_workers=n_workers, mp_context=multiprocessing.get_context("spawn")) as pool:
                futures = {pool.submit(_run_one, j): k for k, j in enumerate(jobs)}
                for fut in as_completed(futures):
                    summaries[futures[fut]] = fut.result()
                    bar.set_postfix(f"{policies[futures[fut]]} done")
                    bar.update(1)
        else:
            for k, j in enumerate(jobs):
                summaries[k] = _run_one(j)
                bar.set_postfix(f"{policies[k]} done")
                bar.update(1)
    runs = {p: Path(j[1]) for p, j in zip(policies, jobs, strict=True)}
    rows = [comparison_row(p, runs[p], s) for p, s in zip(policies, summaries, strict=True)]
    table = rank_and_explain(pd.DataFrame(rows))
    table.to_csv(out / "comparison.csv", index=False)
    plot_comparison(out, runs)
    return table


def compare_main(args) -> int:
    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    table = compare(args.scenario, policies, args.out, years=args.years, seed=args.seed, workers=args.workers,
                    progress=None, allow_plugin=args.allow_plugin)
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(table[["rank", "policy", "dv_corrected_per_sat_per_year_mps", "dv_per_sat_per_year_mps",
                     "drag_dv_per_sat_per_year_mps", "drag_floor_nominal_per_sat_per_year_mps",
                     "mean_altitude_avg_km", "manoeuvres_per_sat_per_year", "max_abs_dev_along_track_m",
                     "time_in_box_fraction"]]
              .to_string(index=False, float_format=lambda x: f"{x:.3f}"))
        for _, row in table.iterrows():
            print(f"  {row['rank']}. {row['policy']}: {row['why']}")
    print(f"wrote {Path(args.out) / 'comparison.csv'} and plots")
    return 0
