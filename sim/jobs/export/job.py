"""``keepsim export DIR``: a run's ephemerides as CCSDS OEM, its manoeuvres as CCSDS OPM and/or CSV.

Reads a run directory (finished, or interrupted: the part files are read the same way) written by
``keepsim run``: ``samples.parquet`` (inertial osculating states), ``manoeuvres.parquet`` and the epoch
(``[scenario] epoch_utc`` of ``DIR/scenario.toml``).

OEM (``--oem OUTDIR``): one KVN file per satellite, ``OUTDIR/<id>.oem`` (characters other than letters,
digits, ``.``, ``_`` and ``-`` in the id become ``_``). Each file has one segment per coast arc
(:mod:`sim.jobs.export.oem`): an arc ends at the next executed impulsive manoeuvre with the pre-burn state and
the next one starts there with the post-burn state (propagated from the nearest sample when the run did not
sample the burn epoch), so no reader interpolates across a velocity jump and the whole span is covered;
``--no-split`` writes one segment per satellite. Every segment has at least two states and declares
``INTERPOLATION = HERMITE`` with the fewest nodes (``INTERPOLATION_DEGREE + 1``, at most 8) whose estimated
error between nodes is within ``--interp-tolerance-m`` (default 1 m); a run sampled too coarsely for that
(LEO at the default 3600 s: hundreds of km in Orekit) is refused with the sample step that would do (about 950 s at
550 km for 1 m). ``--step S`` keeps samples S seconds apart. Samples of a satellite after it re-entered or
failed are left out.

Damaged tables (a tampered or foreign run directory) are refused with one line naming the file, the column and
the first bad row (counting from 0): a ``t_ns`` that is NaT (int64 min), negative, past the end of the
int64-nanosecond clock, or in ``samples.parquet`` not after the satellite's previous sample; a non-finite
state (``x_m`` ... ``vz_mps``) of an active satellite (every row, without a ``status`` column).

OPM (``--opm OUTDIR``): one file per satellite, ``OUTDIR/<id>.opm``: the state and mass at its first
sample and one MANEUVER block per *executed* manoeuvre, in time order: ``MAN_EPOCH_IGNITION`` (epoch +
``t_ns``), ``MAN_DURATION`` (s, 0 for an impulse), ``MAN_DELTA_MASS`` (``mass_after - mass_before``, kg,
<= 0), ``MAN_REF_FRAME = RTN`` and ``MAN_DV_1..3`` (radial, transverse, normal, km/s). A finite burn's
``MAN_DV`` is its total dv along its mean thrust direction (an inertially pointed burn's direction is
given in the RTN frame at burn end).

CSV (``--csv FILE``): every manoeuvre row (executed and refused), sorted by time then satellite, columns

- ``sat_id``: satellite id;
- ``epoch_utc``: ignition epoch, ISO-8601 UTC ``YYYY-MM-DDThh:mm:ss.ffffffZ``;
- ``t_s``, ``t_ns``: ignition time after the scenario epoch in s, and in integer ns (keepsim's clock, exact);
- ``type``: ``impulse`` or ``finite``; ``kind``: what the policy called it (``orbit_raise``, ...);
  ``policy``: the policy that planned it; ``status``: ``executed`` or ``refused_<reason>``;
- ``dv_r_mps``, ``dv_t_mps``, ``dv_n_mps``: executed dv in RTN (radial, transverse, normal), m/s (0 when
  refused); ``dv_mps``: its magnitude, m/s;
- ``planned_dv_r_mps``, ``planned_dv_t_mps``, ``planned_dv_n_mps``: the planned impulse in RTN, m/s (empty
  for finite burns);
- ``duration_s``: burn duration, s (0 for an impulse);
- ``mass_before_kg``, ``mass_after_kg``: wet mass before and after, kg; ``delta_mass_kg``: their difference
  (<= 0), kg.

Empty fields are undefined values (NaN in the table).

Frame. keepsim's inertial frame has +Z along the Earth's rotation axis and an Earth-fixed frame obtained
by rotating it about +Z by GMST (IAU-82): that is the definition of TEME (True Equator, Mean Equinox, of
date), and TLE/OMM imports enter keepsim without rotation for the same reason (:mod:`sim.io.tle`). The
OEM and OPM therefore say ``REF_FRAME = TEME`` by default, with the states exactly as simulated (Orekit:
``FramesFactory.getTEME()``; GMAT: a TEME coordinate system). ``--frame EME2000`` rotates them with
IAU-76 precession and truncated IAU-80 nutation of the scenario epoch (keepsim's frame is TEME *of the
epoch*, held fixed over the run: :func:`sim.kernels.rotations.eme2000_to_teme_matrix`, ~2 m at LEO radius). A TEME
OEM says ``REF_FRAME_EPOCH`` = the scenario epoch; readers that take TEME as a frame of date (Orekit) are
exact only near it, as the axes of date move ~0.14 arcsec a day (~5 m a day at LEO radius): use EME2000 for
long runs. Times are UTC.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import re
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING

from sim.core.constants import EARTH_MU_M3PS2
from sim.core.errors import KeepsimError
from sim.core.time import parse_epoch_utc
from sim.io.ccsds import Oem, OemSegment, Opm, OpmManeuver, format_ccsds_time, format_oem, format_opm
from sim.jobs.arguments import DEFAULT_TOLERANCE_M, FRAMES
from sim.jobs.export.oem import (
    ESTIMATE_MARGIN,
    MAX_NODES,
    accurate_arc,
    arc_nodes,
    burn_impulses,
    choose_nodes,
    max_step_s,
    propagate_gravity,
    thin_arc,
)
from sim.kernels.rotations import eme2000_to_teme_matrix
from sim.record.parquet import read_table

if TYPE_CHECKING:  # numpy is imported where used: building the CLI parser stays light
    import numpy as np

__all__ = ["CSV_COLUMNS", "export_main", "export_run", "oem_files", "oem_segments", "oem_step_problem",
           "opm_documents", "safe_file_stem"]

STATE_COLUMNS = ("x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps")
CSV_COLUMNS = ("sat_id", "epoch_utc", "t_s", "t_ns", "type", "kind", "policy", "status", "dv_r_mps", "dv_t_mps",
               "dv_n_mps", "dv_mps", "planned_dv_r_mps", "planned_dv_t_mps", "planned_dv_n_mps", "duration_s",
               "mass_before_kg", "mass_after_kg", "delta_mass_kg")
_MAN_NEED = ("t_ns", "sat_id", "dv_r_mps", "dv_t_mps", "dv_n_mps", "dv_mps", "duration_s", "status",
             "mass_before_kg", "mass_after_kg")
def export_main(args) -> int:
    """CLI entry: ``args.dir``, ``args.oem``, ``args.opm``, ``args.csv``, ``args.frame``, ``args.no_split``."""
    written = export_run(args.dir, oem_dir=args.oem, opm_dir=args.opm, csv_path=args.csv,
                         frame=getattr(args, "frame", "TEME"), split=not getattr(args, "no_split", False),
                         tolerance_m=getattr(args, "interp_tolerance_m", DEFAULT_TOLERANCE_M),
                         step_s=getattr(args, "step", None))
    for kind, paths in written.items():
        where = Path(paths[0]).parent if kind != "csv" else paths[0]
        print(f"wrote {len(paths)} {kind.upper()} file{'s' if len(paths) != 1 else ''}: {where}")
    return 0


# ----------------------------------------------------------------------------------------------- reading

def _gravity(run_dir: Path) -> dict:
    """``{"zonals_max_degree", "j2"}`` of the run's ``[force_model]`` (defaults 2 and true)."""
    try:
        fm = tomllib.loads((run_dir / "scenario.toml").read_text()).get("force_model", {})
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        fm = {}
    deg, j2 = fm.get("zonals_max_degree", 2), fm.get("j2", True)
    return {"zonals_max_degree": deg if isinstance(deg, int) and 2 <= deg <= 6 else 2, "j2": j2 is not False}


def _run_epoch(run_dir: Path) -> np.datetime64:
    path = run_dir / "scenario.toml"
    try:
        data = tomllib.loads(path.read_text())
        text = data["scenario"]["epoch_utc"]
    except FileNotFoundError:
        raise KeepsimError(f"{run_dir}: not a keepsim run directory (no scenario.toml)") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError) as exc:
        raise KeepsimError(f"{path}: scenario.epoch_utc: cannot read it ({type(exc).__name__}: {exc})") from None

    try:
        return parse_epoch_utc(text)
    except ValueError as exc:
        raise KeepsimError(f"{path}: scenario.{exc}") from None


def _table(run_dir: Path, name: str, need: tuple):
    try:
        df = read_table(run_dir, name)
    except (OSError, ValueError) as exc:  # pyarrow errors derive from these
        raise KeepsimError(f"{run_dir / (name + '.parquet')}: cannot read ({type(exc).__name__}: {exc})") from None
    missing = [c for c in need if c not in df.columns]
    if len(df) and missing:
        raise KeepsimError(f"{run_dir / (name + '.parquet')}: {missing[0]}: missing column")
    return df


def _first_bad_time(t, epoch_ns: int) -> tuple[int | None, str] | None:
    """``(row, why)`` of the first ``t_ns`` that is not a time on keepsim's clock after the epoch (row None: the
    column is not numbers), or None."""
    import numpy as np

    t = np.asarray(t)
    if t.dtype.kind == "f":
        bad = ~np.isfinite(t) | (t != np.round(t))
        if bad.any():
            k = int(np.argmax(bad))
            return k, f"{float(t[k])!r} is not a whole number of nanoseconds"
        t = t.astype(np.int64)
    elif t.dtype.kind not in "iu":
        return None, f"must be integer nanoseconds after the epoch, got {t.dtype} values"
    t = t.astype(np.int64)
    late = np.iinfo(np.int64).max - epoch_ns  # datetime64[ns] ends 2262-04-11
    bad = (t < 0) | (t > late)
    if not bad.any():
        return None
    k = int(np.argmax(bad))
    if t[k] == np.iinfo(np.int64).min:
        return k, "NaT (int64 min), not a time"
    if t[k] < 0:
        return k, f"{int(t[k])} ns is before the epoch"
    return k, f"{int(t[k])} ns is after 2262-04-11, the end of the int64-nanosecond clock"


def _first_repeat(t_ns, sat_id) -> tuple[int, int] | None:
    """``(row, previous row)`` of the first time that is not after the previous one of its satellite, or None."""
    import numpy as np
    import pandas as pd

    codes = pd.factorize(sat_id)[0]
    order = np.argsort(codes, kind="stable")  # each satellite's rows, in table order
    t, c = np.asarray(t_ns, dtype=np.int64)[order], codes[order]
    bad = (c[1:] == c[:-1]) & (t[1:] <= t[:-1])
    if not bad.any():
        return None
    rows = order[1:][bad]
    j = int(np.argmin(rows))
    return int(rows[j]), int(order[:-1][bad][j])


def _check_times(path: Path, df, epoch_ns: int, increasing: bool) -> None:
    """Refuse a table (a tampered or foreign run directory) whose ``t_ns`` holds NaT, negative times or, with
    ``increasing``, a time not after its satellite's previous one: one line naming the file and the row."""
    if not len(df):
        return
    bad = _first_bad_time(df["t_ns"].to_numpy(), epoch_ns)
    if bad is not None:
        where = "" if bad[0] is None else f" row {bad[0]} (counting from 0):"
        raise KeepsimError(f"{path}: t_ns:{where} {bad[1]}; the table is damaged")
    repeat = _first_repeat(df["t_ns"].to_numpy(), df["sat_id"].to_numpy()) if increasing else None
    if repeat is not None:
        k, j = repeat
        raise KeepsimError(f"{path}: t_ns: row {k} (counting from 0): {int(df['t_ns'].iloc[k])} ns is not after "
                           f"row {j} of satellite {df['sat_id'].iloc[k]!s} ({int(df['t_ns'].iloc[j])} ns); a "
                           "satellite's samples must increase in time, the table is damaged")


def _check_states(path: Path, samples) -> None:
    """Refuse a non-finite state in a row that is exported (an active satellite's; every row without a
    ``status`` column): one line naming the file, the column and the first such row."""
    import numpy as np

    for col in STATE_COLUMNS:
        if not np.issubdtype(samples[col].dtype, np.number):
            raise KeepsimError(f"{path}: {col}: must be numbers, got {samples[col].dtype} values")
    x = samples[list(STATE_COLUMNS)].to_numpy(float)
    bad = ~np.isfinite(x)
    if "status" in samples.columns:
        bad &= (samples["status"] == "active").to_numpy()[:, None]
    if bad.any():
        k = int(np.argmax(bad.any(axis=1)))
        c = int(np.argmax(bad[k]))
        raise KeepsimError(f"{path}: {STATE_COLUMNS[c]}: row {k} (counting from 0): {float(x[k, c])!r} in an active "
                           "satellite's state; the table is damaged")


def _times(epoch: np.datetime64, t_ns) -> np.ndarray:
    import numpy as np

    return np.datetime64(epoch, "ns") + np.asarray(t_ns, dtype=np.int64).astype("timedelta64[ns]")


def safe_file_stem(sat_id: str, used: set) -> str:
    """A file name stem for ``sat_id``: letters, digits, ``.``, ``_``, ``-`` kept, others ``_``; unique in ``used``."""
    stem = re.sub(r"[^A-Za-z0-9._-]", "_", str(sat_id)).lstrip(".") or "sat"
    out, k = stem, 1
    while out.lower() in used:
        k += 1
        out = f"{stem}_{k}"
    used.add(out.lower())
    return out


def _rotate(epoch: np.datetime64, state: np.ndarray, frame: str) -> np.ndarray:
    """States (n, 6) from keepsim's frame (TEME of the scenario ``epoch``, held fixed) to ``frame``."""
    import numpy as np

    if frame == "TEME":
        return state

    m = eme2000_to_teme_matrix(epoch)  # r_teme = m @ r_eme: rows @ m is m.T @ each row
    return np.concatenate([state[:, :3] @ m, state[:, 3:] @ m], axis=1)


# ----------------------------------------------------------------------------------------------- OEM

def _active(samples):
    """``(sat_id, rows)`` per satellite in first-sample order: its active, finite samples sorted by time."""
    import numpy as np

    for sid, g in samples.groupby("sat_id", sort=False):
        g = g.sort_values("t_ns", kind="stable").drop_duplicates("t_ns", keep="last")
        keep = np.all(np.isfinite(g[list(STATE_COLUMNS)].to_numpy(float)), axis=1)
        if "status" in g.columns:
            keep &= (g["status"] == "active").to_numpy()
        if keep.any():
            yield sid, g[keep]


def oem_segments(samples, manoeuvres, epoch, *, frame: str = "TEME", split: bool = True,
                 tolerance_m: float = DEFAULT_TOLERANCE_M, step_s: float | None = None,
                 zonals_max_degree: int = 2, j2: bool = True) -> dict:
    """OEM segments per satellite, ``{sat_id: [OemSegment, ...]}`` in first-sample order (see module docstring
    and :mod:`sim.jobs.export.oem`): arcs closed at the burns, each interpolating to ``tolerance_m`` (m) or a
    KeepsimError. ``step_s`` keeps every sample that far apart (a multiple of the sample step; None: all).
    ``zonals_max_degree`` and ``j2`` are the run's ``[force_model]`` (for states propagated to burn epochs).

    ``samples`` and ``manoeuvres`` are the run's tables (pandas DataFrames); ``epoch`` the scenario epoch.
    """
    import numpy as np

    if frame not in FRAMES:
        raise ValueError(f"frame: must be one of {', '.join(FRAMES)}, got {frame!r}")
    if not (math.isfinite(tolerance_m) and tolerance_m > 0):
        raise KeepsimError(f"--interp-tolerance-m: must be a finite distance > 0 m, got {tolerance_m}")
    step_ns = None if step_s is None else int(round(float(step_s) * 1e9))
    if step_ns is not None and step_ns <= 0:
        raise KeepsimError(f"--step: must be > 0 s, got {step_s}")
    epoch = np.datetime64(epoch, "ns")
    burns = burn_impulses(manoeuvres) if split else {}

    def propagate(x, dt_s, accel_rtn_mps2=None):
        return propagate_gravity(x, dt_s, zonals_max_degree, j2, accel_rtn_mps2)


    # keepsim's TEME is that of the scenario epoch, held fixed: say so (CCSDS 502.0-B-2 REF_FRAME_EPOCH)
    frame_epoch = {"REF_FRAME_EPOCH": format_ccsds_time(epoch, 3)} if frame == "TEME" else {}
    out = {}
    for sid, g in _active(samples):
        t_ns = g["t_ns"].to_numpy(np.int64)
        sample_ns = int(np.median(np.diff(t_ns))) if t_ns.size > 1 else 0
        if step_ns is not None and sample_ns and step_ns % sample_ns:
            raise KeepsimError(f"--step: {step_s:g} s is not a multiple of the run's sample step "
                               f"({sample_ns / 1e9:g} s)")
        segs, memo = [], {}
        arcs = arc_nodes(t_ns, g[list(STATE_COLUMNS)].to_numpy(float), burns.get(sid, []), propagate)
        for a, (t, x) in enumerate(arcs):
            t, x = thin_arc(t, x, step_ns)
            t, x, nodes, err = accurate_arc(str(sid), t, x, tolerance_m, propagate, memo)
            x = _rotate(epoch, x, frame)
            comments = (f"keepsim osculating states, arc {a + 1}" + (" (after an impulsive manoeuvre)" if a else "")
                        + f"; Hermite on {nodes} nodes: estimated error {err:.2g} m (tolerance {tolerance_m:g} m, "
                        "margin 4)",)
            segs.append(OemSegment(str(sid), str(sid), epoch + np.timedelta64(int(t[0]), "ns"), t - t[0], x[:, :3],
                                   x[:, 3:], ref_frame=frame, interpolation="HERMITE",
                                   interpolation_degree=nodes - 1, comments=comments, metadata=frame_epoch))
        out[str(sid)] = segs
    return out


# ----------------------------------------------------------------------------------------------- OPM

def opm_documents(samples, manoeuvres, epoch, *, frame: str = "TEME") -> dict:
    """One :class:`sim.io.ccsds.Opm` per satellite: state/mass at its first active sample, executed manoeuvres."""
    import numpy as np

    epoch = np.datetime64(epoch, "ns")
    executed = manoeuvres[manoeuvres["status"] == "executed"] if len(manoeuvres) else manoeuvres
    by_sat = dict(list(executed.groupby("sat_id", sort=False))) if len(executed) else {}
    out = {}
    for sid, g in _active(samples):
        t0 = int(g["t_ns"].iloc[0])
        x0 = _rotate(epoch, g[list(STATE_COLUMNS)].to_numpy(float)[:1], frame)[0]
        mass = float(g["mass_kg"].iloc[0]) if "mass_kg" in g.columns else None
        mans = []
        rows = by_sat[sid].sort_values("t_ns", kind="stable").to_dict("records") if sid in by_sat else []
        for row in rows:
            note = f"{row.get('type', 'impulse')} {row.get('kind', '')} by {row.get('policy', '')}"
            mans.append(OpmManeuver(_times(epoch, [row["t_ns"]])[0],
                                    np.array([row["dv_r_mps"], row["dv_t_mps"], row["dv_n_mps"]], dtype=float),
                                    float(row["duration_s"]),
                                    min(float(row["mass_after_kg"]) - float(row["mass_before_kg"]), 0.0), "RTN",
                                    (note,)))
        out[sid] = Opm(sid, sid, _times(epoch, [t0])[0], x0[:3], x0[3:], tuple(mans), mass_kg=mass,
                       ref_frame=frame, comments=(f"keepsim run: state at the first sample, {len(mans)} executed "
                                                  "manoeuvre(s); MAN_DV in RTN",))
    return out


# ----------------------------------------------------------------------------------------------- CSV

def _csv_text(manoeuvres, epoch) -> str:
    import numpy as np

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    if not len(manoeuvres):
        return buf.getvalue()
    m = manoeuvres.sort_values(["t_ns", "sat_id"], kind="stable")
    times = _times(epoch, m["t_ns"].to_numpy(np.int64))

    def num(x) -> str:
        x = float(x)
        return repr(x) if math.isfinite(x) else ""

    for k, row in enumerate(m.to_dict("records")):
        w.writerow([row["sat_id"], format_ccsds_time(times[k], 6) + "Z", num(row["t_ns"] / 1e9), int(row["t_ns"]),
                    row.get("type", ""), row.get("kind", ""), row.get("policy", ""), row["status"],
                    *(num(row[c]) for c in ("dv_r_mps", "dv_t_mps", "dv_n_mps", "dv_mps")),
                    *(num(row.get(c, math.nan)) for c in ("planned_dv_r_mps", "planned_dv_t_mps", "planned_dv_n_mps")),
                    num(row["duration_s"]), num(row["mass_before_kg"]), num(row["mass_after_kg"]),
                    num(row["mass_after_kg"] - row["mass_before_kg"])])
    return buf.getvalue()


# ----------------------------------------------------------------------------------------------- writing

class _Staged:
    """Files written under temporary names as they are made, renamed together at the end (:meth:`commit`) or
    all removed (:meth:`abort`): a failed export (full disk) leaves no half-written file, and only one file's
    text is in memory at a time."""

    def __init__(self) -> None:
        self.files: list[tuple[Path, Path]] = []

    def write(self, path: Path, text: str) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        self.files.append((tmp, path))
        tmp.write_text(text)

    def commit(self) -> None:
        for tmp, path in self.files:
            os.replace(tmp, path)

    def abort(self) -> None:
        for tmp, _ in self.files:
            try:
                tmp.unlink(missing_ok=True)
            except OSError:
                pass


def _read_checked(run: Path, epoch: np.datetime64, samples_too: bool) -> tuple:
    """The run's manoeuvres (and samples) with their times and exported states checked (damaged tables refused)."""
    import numpy as np

    epoch_ns = int(np.datetime64(epoch, "ns").astype(np.int64))
    manoeuvres = _table(run, "manoeuvres", _MAN_NEED)
    _check_times(run / "manoeuvres.parquet", manoeuvres, epoch_ns, increasing=False)  # any order: sorted on use
    if not samples_too:
        return manoeuvres, None
    samples = _table(run, "samples", ("t_ns", "sat_id") + STATE_COLUMNS)
    if not len(samples):
        raise KeepsimError(f"{run / 'samples.parquet'}: no samples to export")
    _check_times(run / "samples.parquet", samples, epoch_ns, increasing=True)
    _check_states(run / "samples.parquet", samples)
    return manoeuvres, samples


def oem_files(run_dir, samples, manoeuvres, oem_dir, *, frame: str = "TEME", split: bool = True,
              tolerance_m: float = DEFAULT_TOLERANCE_M, step_s: float | None = None) -> list[tuple[Path, str]]:
    """``[(OEM_DIR/<id>.oem, text), ...]``: the OEM files of a run directory's tables (module docstring), all
    computed before any is written (a refusal leaves nothing behind); ``samples`` and ``manoeuvres`` as read
    (and checked) from ``run_dir``, whose ``scenario.toml`` gives the epoch and the force model."""
    import numpy as np

    run = Path(run_dir)
    epoch = _run_epoch(run)
    created = np.datetime64("now", "ns")
    used: set = set()
    out = []
    for sid, segs in oem_segments(samples, manoeuvres, epoch, frame=frame, split=split, tolerance_m=tolerance_m,
                                  step_s=step_s, **_gravity(run)).items():
        note = f"keepsim export of run {run.name}: satellite {sid}, REF_FRAME {frame} (see keepsim export docs)"
        out.append((Path(oem_dir) / f"{safe_file_stem(sid, used)}.oem",
                    format_oem(Oem(tuple(segs), creation_date=created, comments=(note,)), time_decimals=9)))
    return out


def oem_step_problem(ids, states, sample_step_s: float, tolerance_m: float = DEFAULT_TOLERANCE_M) -> str | None:
    """Why OEM files of a fleet sampled every ``sample_step_s`` would be refused, or None: the satellite with
    the lowest perigee (whose states interpolate worst) checked as :func:`sim.jobs.export.oem.accurate_arc`
    checks an arc. ``states`` (n, 6) inertial, m and m/s; unbound orbits are left to the run."""
    import numpy as np

    x = np.asarray(states, dtype=float).reshape(-1, 6)
    r, v = np.linalg.norm(x[:, :3], axis=1), np.linalg.norm(x[:, 3:], axis=1)
    energy = 0.5 * v**2 - EARTH_MU_M3PS2 / r
    h2 = np.sum(np.cross(x[:, :3], x[:, 3:]) ** 2, axis=1)
    a = np.where(energy < 0, -EARTH_MU_M3PS2 / (2.0 * np.where(energy < 0, energy, -1.0)), np.inf)
    e = np.sqrt(np.clip(1.0 - h2 / (EARTH_MU_M3PS2 * a), 0.0, None))
    perigee = np.where(energy < 0, a * (1.0 - e), np.inf)
    if not np.isfinite(perigee).any():
        return None
    k = int(np.argmin(perigee))
    budget = tolerance_m / ESTIMATE_MARGIN
    nodes, err = choose_nodes(x[k], float(sample_step_s), budget, MAX_NODES)
    if nodes is not None:
        return None
    ok = max_step_s(x[k], budget)
    return (f"satellite {ids[k]}: states {sample_step_s:g} s apart interpolate to {err:.3g} m at best (Hermite, "
            f"up to {MAX_NODES} nodes), above the OEM tolerance of {tolerance_m:g} m / {ESTIMATE_MARGIN:g} "
            f"(margin); set sample_step_s <= {math.floor(ok):g} s")


def export_run(run_dir, *, oem_dir=None, opm_dir=None, csv_path=None, frame: str = "TEME",
               split: bool = True, tolerance_m: float = DEFAULT_TOLERANCE_M, step_s: float | None = None) -> dict:
    """Export a run directory; returns ``{"oem": [paths], "opm": [...], "csv": [path]}`` for what was asked.

    Raises :class:`KeepsimError` (one line naming the file or option) for a missing/unreadable run, an empty
    run, a damaged table (a ``t_ns`` that is NaT, negative or, in the samples, not increasing per satellite; a
    non-finite state of an active satellite), or an output that cannot be written.
    """
    import numpy as np

    if oem_dir is None and opm_dir is None and csv_path is None:
        raise KeepsimError("give at least one of --oem OUTDIR, --opm OUTDIR, --csv FILE")
    if frame not in FRAMES:
        raise KeepsimError(f"frame: must be one of {', '.join(FRAMES)}, got {frame!r}")
    run = Path(run_dir)
    if not run.is_dir():
        raise KeepsimError(f"{run}: not a directory")
    epoch = _run_epoch(run)
    manoeuvres, samples = _read_checked(run, epoch, oem_dir is not None or opm_dir is not None)
    written: dict[str, list[Path]] = {}
    created = np.datetime64("now", "ns")
    staged = _Staged()
    try:
        if oem_dir is not None:
            for path, text in oem_files(run, samples, manoeuvres, oem_dir, frame=frame, split=split,
                                        tolerance_m=tolerance_m, step_s=step_s):
                staged.write(path, text)
                written.setdefault("oem", []).append(path)
        if opm_dir is not None:
            used: set = set()
            for sid, opm in opm_documents(samples, manoeuvres, epoch, frame=frame).items():
                path = Path(opm_dir) / f"{safe_file_stem(sid, used)}.opm"
                staged.write(path, format_opm(dataclasses.replace(opm, creation_date=created), time_decimals=9))
                written.setdefault("opm", []).append(path)
        if csv_path is not None:
            staged.write(Path(csv_path), _csv_text(manoeuvres, epoch))
            written["csv"] = [Path(csv_path)]
        staged.commit()
    except OSError as exc:
        staged.abort()
        where = exc.filename or (staged.files[-1][1] if staged.files else run)
        raise KeepsimError(f"{where}: cannot write the export ({exc.strerror or exc})") from None
    return written
