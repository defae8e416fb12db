"""``keepsim screen``: one conjunction screening of a scenario's fleet (and a catalogue) from its epoch.

    keepsim screen SCENARIO.toml [--catalog FILE.tle] --days D --out DIR [--pc-threshold P]

The satellites fly free (no keeping burns) under the scenario's force model; catalogue objects (TLE/OMM,
``--catalog`` or ``[screening] catalog_file``) are propagated with SGP4. Every fleet pair and every fleet -
catalogue pair is screened (:mod:`sim.conjunction.screen`) in windows of one day (the trajectories continue from
window to window, the windows share their boundary sample, so no encounter is lost or doubled). Output::

    DIR/conjunctions.parquet   one row per encounter inside the screening volume: pair, TCA, miss distance,
                               RTN miss, encounter-plane miss, relative speed, Pc, above_threshold
    DIR/cdm/*.cdm              a CCSDS CDM for each encounter above the threshold (Pc or miss limit), states
                               rotated to EME2000 (:func:`sim.conjunction.assess.encounter_cdm`)

Catalogue objects that SGP4 cannot propagate over the horizon (decayed, eccentricity out of range, ...) are
counted, listed (the first :data:`LIST_MAX`) on stderr and left out; element sets more than
:data:`STALE_ELEMENTS_DAYS` from the epoch draw a warning (:func:`check_catalogue`).

:func:`collision_report` reads a run directory's tables and gives the collision figures of a run.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from sim.conjunction import CatalogueGrid, Screener, ScreeningConfig, conjunction_rows, encounter_cdm
from sim.core.errors import KeepsimError, ScenarioError
from sim.io.ccsds import write_cdm
from sim.io.scenario import load_scenario
from sim.io.text import nesting_message
from sim.io.tle import SGP4_ERRORS, catalogue_subset, propagate_catalogue, read_catalogue
from sim.jobs.assemble import build_setup
from sim.jobs.outpaths import check_output_dir
from sim.jobs.progress import Progress
from sim.record.parquet import read_table

#: Rows of one pair whose TCAs differ less than this are the same encounter (seen by several screenings), ns.
SAME_ENCOUNTER_NS = 300 * 1_000_000_000
#: Length of one screening window of ``keepsim screen``, s (bounds memory for long spans).
WINDOW_S = 86400.0
#: Longest screening horizon of ``keepsim screen``, days (ten Julian years; infinity would never end).
MAX_DAYS = 3652.5
#: Element sets older (or newer) than this at the scenario epoch draw a warning, days. A TLE's along-track error
#: in LEO is about 1 km at its epoch and grows by the order of 1-3 km a day (drag mismodelled in B*): after
#: 14 days it is tens of km, beyond the screening volume, so conjunctions with such objects are not credible.
STALE_ELEMENTS_DAYS = 14.0
#: SGP4 is checked at this many evenly spaced times of the horizon (plus its end) before screening.
CHECK_TIMES = 24
#: Objects named in a message about dropped or stale element sets (the count is always complete).
LIST_MAX = 10


@dataclasses.dataclass(frozen=True)
class CatalogueCheck:
    """What :func:`check_catalogue` found: ``kept`` indices, ``dropped`` [(label, first failure as
    ``"error N: meaning at +D d"``)], ``stale`` [(label, age_days)] among the kept, ``read`` (objects in the file)."""

    read: int
    kept: np.ndarray
    dropped: list
    stale: list

    def messages(self, stale_days: float = STALE_ELEMENTS_DAYS) -> list[str]:
        """Warning lines for stderr (empty when every object is fine)."""
        out = []
        if self.dropped:
            names = "; ".join(f"{nm} ({why})" for nm, why in self.dropped[:LIST_MAX])
            more = f"; and {len(self.dropped) - LIST_MAX} more" if len(self.dropped) > LIST_MAX else ""
            out.append(f"{len(self.dropped)} of {self.read} catalogue objects dropped, SGP4 cannot propagate them "
                       f"over the span: {names}{more}")
        if self.stale:
            names = "; ".join(f"{nm} ({age:+.1f} d)" for nm, age in self.stale[:LIST_MAX])
            more = f"; and {len(self.stale) - LIST_MAX} more" if len(self.stale) > LIST_MAX else ""
            out.append(f"{len(self.stale)} screened catalogue objects have element sets more than {stale_days:g} days "
                       f"from the scenario epoch (SGP4 errors of tens of km): {names}{more}")
        return out


def check_catalogue(cat, epoch, days: float, stale_days: float = STALE_ELEMENTS_DAYS) -> CatalogueCheck:
    """Objects of ``cat`` that SGP4 propagates at :data:`CHECK_TIMES` + 1 times over ``[epoch, epoch + days]``
    (kept) and those it cannot (dropped, with the first error code), and the kept ones whose element epoch is
    more than ``stale_days`` from ``epoch`` (the age, d, is epoch minus element epoch)."""

    labels = [f"{nid} {nm}".strip() if nm and nid not in nm else (nm or nid)
              for nid, nm in zip(cat.norad_ids, cat.names, strict=True)]
    t_s = np.linspace(0.0, days * 86400.0, CHECK_TIMES + 1)
    err = propagate_catalogue(cat, epoch, t_s).error_code if len(cat) else np.zeros((0, t_s.size), np.uint8)
    bad = np.any(err != 0, axis=1)
    dropped = []
    for i in np.flatnonzero(bad):
        k = int(np.argmax(err[i] != 0))
        code = int(err[i, k])
        dropped.append((labels[i], f"error {code}: {SGP4_ERRORS.get(code, 'unknown')} at +{t_s[k] / 86400:.2f} d"))
    kept = np.flatnonzero(~bad)
    age_d = (np.datetime64(epoch, "ns") - cat.epochs_utc) / np.timedelta64(1, "s") / 86400.0
    stale = [(labels[i], float(age_d[i])) for i in kept if abs(age_d[i]) > stale_days]
    return CatalogueCheck(len(cat), kept, dropped, stale)


def screen_scenario(scenario, days: float, catalog=None, pc_threshold: float | None = None,
                    progress: bool | None = False):
    """Screen a loaded scenario over ``days`` from its epoch: ``(rows, cdms, counts)``.

    ``catalog`` is a path (default: the scenario's ``catalog_file``); ``pc_threshold`` overrides the scenario's;
    ``progress``: a bar of the screened days on stderr (None: when stderr is a terminal).
    """

    if not 0 < days <= MAX_DAYS:
        raise KeepsimError(f"--days: must be > 0 and <= {MAX_DAYS:g} days, got {days}")
    setup = build_setup(scenario)
    fleet = setup.fleet
    config = ScreeningConfig.from_scenario(scenario.screening)
    if pc_threshold is not None:
        if not 0 < pc_threshold <= 1:
            raise KeepsimError(f"--pc-threshold: must be in (0, 1], got {pc_threshold}")
        config = dataclasses.replace(config, pc_threshold=float(pc_threshold))
    path = catalog if catalog is not None else scenario.screening.catalog_file
    cat, check = None, None
    if path:
        if not Path(path).is_file():
            raise KeepsimError(f"--catalog: file not found: {path}")
        full = read_catalogue(path)
        check = check_catalogue(full, scenario.epoch, days)
        cat = CatalogueGrid(catalogue_subset(full, check.kept), scenario.epoch)
    form = getattr(scenario, "formation", None)
    exclude = [(form.chief, form.deputy)] if form is not None else []
    screener = Screener(config, setup.force, fleet.ids, cat, exclude_pairs=exclude, cr_area_m2=fleet.cr_area_m2)
    state = fleet.state_eci.copy()
    active = fleet.status == 0
    rows, cdms = [], []
    t0, end = 0.0, days * 86400.0
    bar = Progress(days, "keepsim screen", unit="d", enabled=progress,
                   fmt="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} d screened "
                       "[{elapsed} elapsed, ETA {remaining}]{postfix}")
    while t0 < end - 1e-6:
        span = min(WINDOW_S, end - t0)
        res = screener.screen(t0, state, fleet.mass_kg, fleet.cd_area_m2, active, horizon_s=span)
        new = conjunction_rows(res.encounters, res.names, res.pc, res.pc_status, 0, t0)
        for k, row in enumerate(new):
            row["above_threshold"] = bool(res.action[k])
            if res.action[k]:
                e = res.encounters
                names = (res.names[e.i[k]], res.names[e.j[k]])
                man = ("YES", "YES" if e.j[k] < res.n_fleet else "NO")
                cdms.append(encounter_cdm(e, k, names, scenario.epoch, res.cov1_rtn_m2[k], res.cov2_rtn_m2[k],
                                          float(res.pc[k]), config.hbr_m, t0,
                                          maneuverable=man))
        rows += new
        last = res.states[: res.n_fleet, -1]
        state = state.copy()
        state[res.fleet_rows] = last
        active = active.copy()
        active[res.fleet_rows] &= np.all(np.isfinite(last), axis=1)
        t0 += float(res.t_rel_s[-1])
        bar.set_postfix(f"{len(rows)} conjunctions")
        bar.update_to(min(t0, end) / 86400.0)
    bar.close()
    counts = {"satellites": len(fleet), "catalogue_objects": len(cat) if cat is not None else 0,
              "catalogue_read": check.read if check else 0, "catalogue_dropped": len(check.dropped) if check else 0,
              "catalogue_stale": len(check.stale) if check else 0,
              "catalogue_messages": check.messages() if check else [],
              "conjunctions": len(rows), "above_threshold": len(cdms), "days": days,
              "pc_threshold": config.pc_threshold}
    return rows, cdms, counts


def write_outputs(out, rows: list[dict], cdms: list) -> Path:
    """Write ``conjunctions.parquet`` and ``cdm/*.cdm`` under ``out``; returns the table's path."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols = ("screened_t_ns", "primary_id", "secondary_id", "tca_ns", "miss_m", "miss_r_m", "miss_t_m", "miss_n_m",
            "miss_xi_m", "miss_zeta_m", "relative_speed_mps", "pc", "pc_status", "above_threshold", "kind")
    types = {"primary_id": pa.string(), "secondary_id": pa.string(), "pc_status": pa.string(), "kind": pa.string(),
             "screened_t_ns": pa.int64(), "tca_ns": pa.int64(), "above_threshold": pa.bool_()}
    table = pa.table({c: pa.array([r.get(c) for r in rows], type=types.get(c, pa.float64())) for c in cols})
    path = out / "conjunctions.parquet"
    pq.write_table(table, path)
    cdm_dir = out / "cdm"
    if cdm_dir.exists():
        for p in cdm_dir.glob("*.cdm"):
            p.unlink()
    if cdms:
        cdm_dir.mkdir(exist_ok=True)
        for c in cdms:
            write_cdm(cdm_dir / f"{c.message_id.removeprefix('KEEPSIM-').replace(' ', '_')}.cdm", c)
    return path


def screen_main(args) -> int:
    """Entry of ``keepsim screen``; ``args`` has ``scenario``, ``catalog``, ``days``, ``out``, ``pc_threshold``."""

    check_output_dir(args.out, "--out")
    try:
        scenario = load_scenario(args.scenario)
    except RecursionError:
        line, message = nesting_message(args.scenario, toml=True)
        raise ScenarioError([f"{args.scenario}:{line}: toml: {message}"]) from None
    rows, cdms, counts = screen_scenario(scenario, float(args.days), getattr(args, "catalog", None),
                                         getattr(args, "pc_threshold", None), progress=None)
    path = write_outputs(args.out, rows, cdms)
    for line in counts["catalogue_messages"]:
        print(f"keepsim screen: warning: {line}", file=sys.stderr)
    cat_text = (f"{counts['catalogue_objects']} of {counts['catalogue_read']} catalogue objects screened "
                f"({counts['catalogue_dropped']} dropped: SGP4 fails)" if counts["catalogue_dropped"] else
                f"{counts['catalogue_objects']} catalogue objects")
    print(f"{counts['satellites']} satellites, {cat_text}, "
          f"{counts['days']:g} days: "
          f"{counts['conjunctions']} conjunctions in the volume, {counts['above_threshold']} above threshold "
          f"(Pc > {counts['pc_threshold']:g}) -> {path}" + (f", {len(cdms)} CDMs in {Path(args.out) / 'cdm'}"
                                                            if cdms else ""))
    return 0


def collision_report(out_dir) -> dict:
    """Collision figures of a run directory: conjunctions found, above threshold, avoidance manoeuvres and
    their dv, and the encounters still above threshold at their last assessment (the last screening that saw
    them, or the nonlinear check of the avoidance planned for them)."""

    out = Path(out_dir)
    conj = read_table(out, "conjunctions") if (out / "conjunctions.parquet").exists() else None
    man = read_table(out, "manoeuvres")
    ev = read_table(out, "events")
    doc = {"conjunction_rows": 0, "encounters": 0, "encounters_above_threshold": 0, "left_above_threshold": 0}
    if conj is not None and len(conj):
        c = conj[conj["kind"].isin(["screening", "avoidance_check"])].reset_index(drop=True)
        c["row"] = np.arange(len(c))
        c = c.sort_values(["primary_id", "secondary_id", "tca_ns"], kind="stable")
        gap = c["tca_ns"].diff().abs() > SAME_ENCOUNTER_NS
        new_pair = (c["primary_id"] != c["primary_id"].shift()) | (c["secondary_id"] != c["secondary_id"].shift())
        c["encounter"] = np.cumsum((gap | new_pair).to_numpy())
        c = c.sort_values(["screened_t_ns", "row"], kind="stable")
        groups = c.groupby("encounter", sort=False)
        last = groups.tail(1)
        doc.update(conjunction_rows=int(len(conj)), encounters=int(len(last)),
                   encounters_above_threshold=int(groups["above_threshold"].any().sum()),
                   left_above_threshold=int(last["above_threshold"].sum()),
                   min_final_miss_m=float(last["miss_m"].min()) if len(last) else None,
                   max_final_pc=float(last["pc"].max()) if len(last) else None)
    if len(man):
        av = man[(man["kind"] == "avoidance") & (man["status"] == "executed")]
        doc.update(avoidance_burns=int(len(av)), avoidance_dv_mps=float(av["dv_mps"].sum()),
                   total_dv_mps=float(man.loc[man["status"] == "executed", "dv_mps"].sum()))
    if len(ev):
        counts = ev["kind"].value_counts()
        for k in ("conjunction", "avoidance_planned", "avoidance_failed", "plan_shifted", "plan_deferred"):
            doc[f"events_{k}"] = int(counts.get(k, 0))
    return doc
