"""Finishing a run (:func:`finalize_run`): the final tables, ``formation.parquet``, ``summary.json``, the
recording and the OEM files staged under temporary names, then committed through :mod:`sim.jobs.rundir`, so that
a kill or SIGTERM at any step leaves a directory that ``--resume`` finishes exactly.

The extra products of ``[output] formats`` are made here, from the final tables: ``"rerun"``, the recording
``DIR/<name>.rrd`` (:func:`recording_path`; ``--rrd`` wins), and ``"oem"``, the OEM files ``DIR/oem/<id>.oem``
that ``keepsim export DIR --oem DIR/oem`` writes (:func:`stage_oem`); :func:`output_estimate` says how large
a run's output will be, before it starts.
"""

from __future__ import annotations

import json
from pathlib import Path

from sim.core.errors import KeepsimError
from sim.jobs.assemble import earth_model
from sim.jobs.export import oem_files, safe_file_stem
from sim.jobs.outpaths import estimate_output
from sim.jobs.rundir import OEM_DIR, RunInterrupted, commit_record, complete_commit, write_text
from sim.record.formation import formation_table, pairs_from_scenario
from sim.record.parquet import STAGED_SUFFIX, TABLES, ParquetRecorder
from sim.record.summary import build_summary, summary_json

__all__ = ["finalize_run", "output_estimate", "recording_bytes", "recording_path", "rrd_meta", "stage_formation",
           "stage_oem", "summarise"]


def finalize_run(scenario, opts, sim, setup, out: Path, recorder: ParquetRecorder, wall: float, rrd, interrupted,
                 faults) -> dict:
    """Write the final tables, summary and extra products (recording, OEM files) under temporary names, then
    commit them.

    Steps (the ``finalize:<n>`` fault points): 1 the final checkpoint is saved; 2 the tables are staged
    (``<table>.parquet.partial``); 3 ``formation.parquet`` and ``summary.json`` are staged; 4 the recording
    and the OEM files are staged; then, unless SIGTERM came meanwhile (the run stops, resumable), the commit record
    ``finalize.json`` is written (5) and :func:`complete_commit` renames the staged files, removes the parts
    and the checkpoint and finally the commit record (6-9). Before the commit record a resume finalises again
    from the final checkpoint; after it a resume only completes the commit; SIGTERM after it is ignored
    (what remains is a few renames). OEM files that cannot meet the interpolation tolerance (a satellite
    sampled too coarsely for its orbit) do not hold the run back: it is committed without them, then a
    KeepsimError says how to export them.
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
    oem_problem = None
    if "oem" in (scenario.output.formats or ()):
        try:
            staged.update(stage_oem(out, tables["samples"], tables["manoeuvres"]))
        except KeepsimError as exc:  # the run's record is committed all the same; the files can be exported later
            oem_problem = str(exc)
    faults("finalize", 4)
    stop_if_terminated(out, interrupted)
    commit_record(out, list(staged.values()))
    faults("finalize", 5)
    complete_commit(out, faults)
    if oem_problem is not None:
        raise KeepsimError(f"{out}: the run has finished and its tables and summary are written, but not its OEM "
                           f"files: {oem_problem}; write them with keepsim export {out} --oem {out / OEM_DIR}")
    return summary


def recording_path(scenario, out: Path, rrd: str | None) -> str | None:
    """The recording a run writes: ``rrd`` (``--rrd``), else ``DIR/<name>.rrd`` when ``[output] formats`` has
    ``"rerun"`` (the run's name made a safe file name), else None."""
    if rrd is not None:
        return rrd
    if "rerun" in (scenario.output.formats or ()):
        return str(Path(out) / f"{safe_file_stem(scenario.name, set())}.rrd")
    return None


def output_estimate(scenario, out: Path, rrd: str | None):
    """The :class:`sim.jobs.outpaths.OutputEstimate` of a run of ``scenario`` into ``out`` (with its recording,
    if it writes one: ``rrd`` or ``formats = ["rerun"]``), from the scenario alone (its shells' totals and
    explicit satellites, imports included), before anything is built."""
    n = sum(int(shell.total) for shell in scenario.shells) + len(scenario.satellites)
    step_s = scenario.output.sample_step_s
    recording = recording_bytes(n, scenario.duration_s, step_s) if recording_path(scenario, out, rrd) else 0.0
    return estimate_output(n, scenario.duration_s, step_s, recording)


def recording_bytes(n_sats: int, duration_s: float, sample_step_s: float) -> float:
    """Estimated size of a run's recording, bytes: the dense points of
    :func:`sim.record.rerun.dense_plan` over its dense span plus the samples elsewhere, at
    ``sim.record.rerun.BYTES_PER_POINT_BUDGET`` each."""
    from sim.record.rerun import BYTES_PER_POINT_BUDGET, dense_plan

    step_s, span_s = dense_plan(n_sats, duration_s)
    points = n_sats * (span_s / step_s + (duration_s - span_s) / sample_step_s + 1)
    return BYTES_PER_POINT_BUDGET * points


def stage_oem(out: Path, samples, manoeuvres) -> dict:
    """The OEM files of the final tables written as ``DIR/oem/<id>.oem.partial``: ``{key: (staged, final)}`` for
    the commit record. All are computed before any is written (a refusal, a KeepsimError, writes nothing)."""
    dest = out / OEM_DIR
    files = oem_files(out, samples, manoeuvres, dest)
    dest.mkdir(exist_ok=True)
    staged = {}
    for path, text in files:
        tmp = path.with_name(path.name + STAGED_SUFFIX)
        write_text(tmp, text, replace=False)
        staged[f"{OEM_DIR}/{path.name}"] = (tmp, path)
    return staged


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
            "name": scenario.name, "formation_pairs": pairs_from_scenario(scenario)}
