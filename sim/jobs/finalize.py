"""Finishing a run (:func:`finalize_run`): the final tables, ``formation.parquet``, ``summary.json`` and the
``--rrd`` recording staged under temporary names, then committed through :mod:`sim.jobs.rundir`, so that a kill or
SIGTERM at any step leaves a directory that ``--resume`` finishes exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

from sim.jobs.assemble import earth_model
from sim.jobs.rundir import RunInterrupted, commit_record, complete_commit, write_text
from sim.record.formation import formation_table, pairs_from_scenario
from sim.record.parquet import STAGED_SUFFIX, TABLES, ParquetRecorder
from sim.record.summary import build_summary, summary_json

__all__ = ["finalize_run", "rrd_meta", "stage_formation", "summarise"]


def finalize_run(scenario, opts, sim, setup, out: Path, recorder: ParquetRecorder, wall: float, rrd, interrupted,
                 faults) -> dict:
    """Write the final tables, summary (and ``--rrd``) under temporary names, then commit them.

    Steps (the ``finalize:<n>`` fault points): 1 the final checkpoint is saved; 2 the tables are staged
    (``<table>.parquet.partial``); 3 ``formation.parquet`` and ``summary.json`` are staged; 4 the recording
    is staged; then, unless SIGTERM came meanwhile (the run stops, resumable), the commit record
    ``finalize.json`` is written (5) and :func:`complete_commit` renames the staged files, removes the parts
    and the checkpoint and finally the commit record (6-9). Before the commit record a resume finalises again
    from the final checkpoint; after it a resume only completes the commit; SIGTERM after it is ignored
    (what remains is a few renames).
    """
    import pandas as pd

    staged = recorder.stage_final()
    faults("finalize", 2)
    stop_if_terminated(out, interrupted)
    tables = {name: pd.read_parquet(path) for name, (path, _) in staged.items() if name in TABLES}
    formation = stage_formation(scenario, setup, out, tables["samples"])
    if formation is not None:
        staged["formation"] = (out / ("formation.parquet" + STAGED_SUFFIX), out / "formation.parquet")
    text = summary_json(summarise(scenario, opts, sim, setup, tables["samples"], tables["manoeuvres"], wall))
    summary = json.loads(text)  # what the file holds (and what a resume of the finished run reads)
    summary_path = out / "summary.json"
    write_text(summary_path.with_name(summary_path.name + STAGED_SUFFIX), text, replace=False)
    staged["summary"] = (summary_path.with_name(summary_path.name + STAGED_SUFFIX), summary_path)
    faults("finalize", 3)
    if rrd:
        from sim.record.rerun import write_rrd

        target = Path(rrd)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + STAGED_SUFFIX)
        kwargs = {"formation": formation} if formation is not None and len(formation) else {}
        meta = {**rrd_meta(scenario), "boxes": summary.get("boxes") or None}  # limit lines on the deviations
        write_rrd(tmp, tables["samples"], tables["manoeuvres"], tables["events"], meta, **kwargs)
        staged["rrd"] = (tmp, target)
    faults("finalize", 4)
    stop_if_terminated(out, interrupted)
    commit_record(out, list(staged.values()))
    faults("finalize", 5)
    complete_commit(out, faults)
    return summary


def stop_if_terminated(out: Path, interrupted: dict) -> None:
    """Before the commit point, SIGTERM stops the finalisation (the final checkpoint makes it resumable)."""
    if interrupted["term"]:
        raise RunInterrupted(f"{out}: run interrupted while finishing (SIGTERM); finish it with: "
                             f"keepsim run --resume {out}")


def stage_formation(scenario, setup, out: Path, samples):
    """``formation.parquet`` (staged): relative motion of each chief/deputy pair, from the samples; the table
    or None when the scenario has no pairs."""

    pairs = pairs_from_scenario(scenario)
    if not pairs:
        return None
    tables = [formation_table(samples, [(p["chief"], p["deputy"])], setup.force.earth, p["limit_m"]) for p in pairs]
    import pandas as pd

    table = pd.concat(tables, ignore_index=True)
    staged = out / ("formation.parquet" + STAGED_SUFFIX)
    table.to_parquet(staged, index=False)
    return pd.read_parquet(staged)


def summarise(scenario, opts, sim, setup, samples, manoeuvres, wall: float) -> dict:
    boxes = sim.policy.boxes() if hasattr(sim.policy, "boxes") else {}
    extra = {}
    if hasattr(sim.policy, "summary_extra"):
        extra = sim.policy.summary_extra(samples, manoeuvres, setup.engine.duration_ns / 1e9)
    for task in sim.tasks:
        if hasattr(task, "summary_extra"):
            extra.update(task.summary_extra())
    return build_summary(scenario_name=scenario.name, policy_name=opts["policy"], seed=opts["seed"],
                         duration_s=setup.engine.duration_ns / 1e9, wall_time_s=wall, fleet=sim.fleet,
                         initial_mass_kg=setup.initial_mass_kg, samples=samples, manoeuvres=manoeuvres,
                         boxes=boxes, extra=extra, earth=setup.force.earth, atmosphere=setup.force.atmosphere,
                         n_fallback_plans=int(getattr(sim.policy, "n_fallbacks", 0) or 0))


def rrd_meta(scenario) -> dict:
    earth = earth_model(scenario)
    return {"epoch_utc": scenario.epoch_utc, "re_m": earth.re_m, "flattening": earth.flattening,
            "name": scenario.name}
