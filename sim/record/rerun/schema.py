"""Rerun recording format: timeline and property names, input table columns, :class:`RecordingMeta`.

What the writer (:mod:`sim.record.rerun.recorder`) and the reader (:mod:`sim.record.rerun.read`) agree
on: the names in the recording, the columns each input table must have, which sample columns are plotted
under which family and unit, the escaping of ids into entity-path parts, and the checks of the tables.
The entity layout is described in :mod:`sim.record.rerun`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import rerun as rr

from sim.core.constants import EARTH_FLATTENING, EARTH_RE_M
from sim.core.time import parse_epoch_utc
from sim.record.rerun.dense import DEFAULT_DENSE_STEP_S

__all__ = ["APPLICATION_ID", "DEFAULT_BATCH_ROWS", "DEFAULT_FORMATION_TRAIL_SAMPLES", "DEV_TITLES",
           "EVENT_COLUMNS", "FAULT_WORDS", "FORMATION_COLUMNS", "MANOEUVRE_COLUMNS", "M_PER_KM",
           "OK_BURN_STATUSES", "PROPERTY_NAME", "SAMPLE_COLUMNS", "TIMELINE", "RecordingMeta",
           "dev_title"]

TIMELINE = "sim_time"
APPLICATION_ID = "keepsim"
PROPERTY_NAME = "keepsim"
M_PER_KM = 1000.0
DEFAULT_FORMATION_TRAIL_SAMPLES = 2
DEFAULT_BATCH_ROWS = 500_000

SAMPLE_COLUMNS = ("t_ns", "sat_id", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps",
                  "altitude_m", "dv_cum_mps", "status")
MANOEUVRE_COLUMNS = ("t_ns", "sat_id", "dv_r_mps", "dv_t_mps", "dv_n_mps", "dv_mps", "kind", "policy",
                     "status")
EVENT_COLUMNS = ("t_ns", "sat_id", "kind", "message")
#: Formation table (long format, one row per pair and time); ``rn_limit_m`` is optional.
FORMATION_COLUMNS = ("t_ns", "chief", "deputy", "r_rtn_r_m", "r_rtn_t_m", "r_rtn_n_m",
                     "de_x_m", "de_y_m", "di_x_m", "di_y_m", "rn_sep_m")
#: Burn statuses logged at INFO; any other status (refused, rejected, failed, ...) is logged at WARN.
OK_BURN_STATUSES = frozenset({"executed", "planned", "scheduled", "applied", "ok", ""})
#: An event whose kind contains one of these is logged at WARN (unless the table has a ``level`` column).
FAULT_WORDS = ("fault", "fail", "error", "refus", "reject", "abort", "reentr", "empty", "collision", "lost")
#: (sample columns, the first present is used; plot family; scale to the plotted unit). The engine writes
#: a policy's tracked ``along_track_m`` as ``dev_along_track_m``.
_FAMILIES = ((("altitude_m",), "altitude", 1.0 / M_PER_KM),
             (("along_track_m", "dev_along_track_m"), "along_track", 1.0),
             (("dv_cum_mps",), "dv_cum", 1.0))
#: Titles in words of the deviations a policy tracks (``dev_<name>`` columns, ``<name>`` without unit).
DEV_TITLES = {"along_track": "Along-track deviation", "a_decay": "Semi-major axis decay",
              "a": "Semi-major axis deviation", "ex": "Eccentricity x deviation",
              "ey": "Eccentricity y deviation", "i": "Inclination deviation",
              "raan": "RAAN deviation", "ltan": "Local time of the node deviation",
              "ground_track": "Ground-track deviation", "ground_track_rms": "Ground-track RMS deviation",
              "formation_de_err": "Relative e-vector error (a de)",
              "formation_di_err": "Relative i-vector error (a di)",
              "formation_along_err": "Formation along-track error", "formation_rn_sep": "Radial-normal separation"}
_UNITS = (("_mps", "m/s"), ("_rad", "rad"), ("_deg", "deg"), ("_km", "km"), ("_m", "m"), ("_s", "s"))


def dev_title(column: str) -> str:
    """``dev_along_track_m`` -> ``Along-track deviation (m)``: a deviation column's title in words."""
    name = column[4:] if column.startswith("dev_") else column
    unit = next((u for suffix, u in _UNITS if name.endswith(suffix)), "")
    stem = name[: -len(next(s for s, u in _UNITS if u == unit))] if unit else name
    words = DEV_TITLES.get(stem, stem.replace("_", " ").capitalize())
    return f"{words} ({unit})" if unit else words


VALUE_NAMES = {"altitude": "altitude_km", "along_track": "along_track_m", "dv_cum": "dv_cum_mps",
                "formation/rn_sep": "rn_sep_m", "formation/rn_limit": "rn_limit_m"}


@dataclass(frozen=True)
class RecordingMeta:
    """What the recording needs to know about the scenario.

    Attributes
    ----------
    epoch_utc : scenario epoch, ISO-8601 UTC (``"2026-01-01T00:00:00Z"``); ``t_ns`` counts from it.
    run_name : the recording's name in the viewer (a mapping may give it as ``name``).
    re_m : equatorial radius of the drawn Earth ellipsoid, m.
    flattening : its flattening (polar radius ``re_m (1 - flattening)``).
    rn_limit_m : radial-normal separation limit drawn with the formation plots, m (None: not drawn,
        unless the formation table has an ``rn_limit_m`` column).
    boxes : the policy's box half-widths by tracked deviation (``{"along_track_m": 5000.0}``, the
        keys of ``summary.json``'s ``boxes``): drawn as limit lines on the chosen satellite's deviation.
    focus_sat : the satellite whose deviations are plotted with their limits (None: the first one seen).
    earth_fixed : draw the 3-D view in the Earth-fixed frame (the Earth still, the orbits turning) instead
        of the inertial frame (the Earth turning).
    dense_step_s : spacing of the viewer's positions between samples, s (:mod:`sim.record.rerun.dense`).
    formation_pairs : the scenario's formation pairs ``(chief, deputy, limit_m or None)`` (mappings with
        those keys are accepted): the formation views are in the first blueprint, and a recorder that is
        given no formation table (the live one of ``--spawn``) makes the pairs' rows from its samples.
    """

    epoch_utc: str
    run_name: str = "keepsim"
    re_m: float = EARTH_RE_M
    flattening: float = EARTH_FLATTENING
    rn_limit_m: float | None = None
    boxes: Mapping[str, float] | None = None
    focus_sat: str | None = None
    earth_fixed: bool = False
    dense_step_s: float = DEFAULT_DENSE_STEP_S
    formation_pairs: tuple = ()

    def __post_init__(self) -> None:
        parse_epoch_utc(self.epoch_utc)
        object.__setattr__(self, "formation_pairs", tuple(_pair(p) for p in self.formation_pairs))
        if not (np.isfinite(self.re_m) and self.re_m > 0):
            raise ValueError(f"re_m: must be a finite radius > 0 m, got {self.re_m}")
        if not 0.0 <= self.flattening < 0.1:
            raise ValueError(f"flattening: must be in [0, 0.1), got {self.flattening}")
        if self.rn_limit_m is not None and not self.rn_limit_m > 0:
            raise ValueError(f"rn_limit_m: must be > 0 m or None, got {self.rn_limit_m}")
        if not (np.isfinite(self.dense_step_s) and self.dense_step_s > 0):
            raise ValueError(f"dense_step_s: must be a finite step > 0 s, got {self.dense_step_s}")
        for key, value in (self.boxes or {}).items():
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ValueError(f"boxes[{key!r}]: must be a half-width > 0, got {value!r}")

    @classmethod
    def coerce(cls, meta: RecordingMeta | Mapping) -> RecordingMeta:
        """A :class:`RecordingMeta` from itself or from a mapping (keys it does not know are ignored)."""
        if isinstance(meta, RecordingMeta):
            return meta
        if not isinstance(meta, Mapping) or "epoch_utc" not in meta:
            raise ValueError(f"meta: expected a RecordingMeta or a mapping with 'epoch_utc', got {meta!r}")
        keys = ("epoch_utc", "run_name", "re_m", "flattening", "rn_limit_m", "boxes", "focus_sat", "earth_fixed",
                "dense_step_s", "formation_pairs")
        fields = {k: meta[k] for k in keys if meta.get(k) is not None}
        if "run_name" not in fields and meta.get("name") is not None:       # the scenario's name
            fields["run_name"] = str(meta["name"])
        return cls(**fields)


def _pair(pair) -> tuple[str, str, float | None]:
    """``(chief, deputy, limit_m)`` from such a tuple or a mapping (``pairs_from_scenario``'s rows)."""
    if isinstance(pair, Mapping):
        pair = (pair.get("chief"), pair.get("deputy"), pair.get("limit_m"))
    if len(pair) != 3 or not all(isinstance(x, str) and x for x in pair[:2]):
        raise ValueError(f"formation_pairs: expected (chief, deputy, limit_m) with satellite ids, got {pair!r}")
    limit = None if pair[2] is None else float(pair[2])
    if limit is not None and not (np.isfinite(limit) and limit > 0):
        raise ValueError(f"formation_pairs: limit_m must be > 0 m or None, got {pair[2]!r}")
    return pair[0], pair[1], limit


def require(df: pd.DataFrame, columns: Sequence[str], table: str) -> None:
    if not isinstance(df, pd.DataFrame):
        raise ValueError(f"{table}: expected a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{table}: missing columns {missing}; expected at least {list(columns)}")


def plotted_columns(columns) -> tuple[list[tuple[str, str, float]], list[str]]:
    """The sample columns plotted as the named families ``(column, family, scale)`` and the other
    ``dev_*`` columns (plotted under ``plots/dev``)."""
    families = []
    for names, family, scale in _FAMILIES:
        found = [c for c in names if c in columns]
        if found:
            families.append((found[0], family, scale))
    used = {c for c, _, _ in families}
    return families, [c for c in columns if str(c).startswith("dev_") and c not in used]


def check_ids(df: pd.DataFrame, columns: Sequence[str], table: str) -> None:
    for c in columns:
        bad = (df[c].isna() | (df[c].astype(str) == "")).to_numpy(bool)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{table}.{c}: must be a non-empty satellite id, got {df[c].iloc[row]!r} "
                             f"in row {row}")


def entity_part(name: str) -> str:
    return rr.escape_entity_path_part(str(name))
