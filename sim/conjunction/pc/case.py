"""The ``keepsim pc CASE.json`` case file: validation of the JSON fields and the JSON-ready Pc report."""

from __future__ import annotations

import json
import math

import numpy as np

from sim.conjunction.pc.encounter import cov_rtn_to_eci
from sim.conjunction.pc.estimate import METHODS, probability_of_collision
from sim.conjunction.pc.monte_carlo import McResult
from sim.conjunction.pc.plane import PcStatus
from sim.core.constants import EARTH_MU_M3PS2, EARTH_RE_M
from sim.core.errors import KeepsimError
from sim.core.plausible import MAX_ALTITUDE_M, MIN_OBJECT_ALTITUDE_M, MIN_OBJECT_SPEED_MPS
from sim.io.schema.types import REQUIRED, Field, Section, unit_of
from sim.io.text import ReadMessages, read_document

__all__ = ["PcInputError", "SYMMETRY_RTOL", "pc_from_case_file"]


class PcInputError(KeepsimError, ValueError):
    """A bad conjunction case file: one line, ``"<file>: <field>: <what is wrong>"``."""


F = Field
#: The fields of a case file (units from the key names; the covariances in the frame ``cov_frame`` names).
CASE = Section("", "One conjunction: the two objects' states and covariances, the hard-body radius, the method.", (
    F("r1_m", "floats", "Position of object 1 (inertial).", REQUIRED, length=3),
    F("v1_mps", "floats", "Velocity of object 1.", REQUIRED, length=3),
    F("cov1_m2", "floats", "Covariance of object 1, 3x3 (position) or 6x6 (state).", REQUIRED),
    F("r2_m", "floats", "Position of object 2.", REQUIRED, length=3),
    F("v2_mps", "floats", "Velocity of object 2.", REQUIRED, length=3),
    F("cov2_m2", "floats", "Covariance of object 2.", REQUIRED),
    F("hbr_m", "float", "Combined hard-body radius.", REQUIRED, ge=0),
    F("method", "str", "Pc method.", "foster", choices=tuple(METHODS)),
    F("cov_frame", "str", "Frame of the covariances: inertial, or each object's own RTN frame.", "eci",
      choices=("eci", "rtn")),
    F("n_samples", "int", "Monte Carlo trials.", 1_000_000, ge=1, le=10**9),
    F("seed", "int", "Monte Carlo seed.", 0, ge=0, le=2**63 - 1),
    F("comment", "str", "Free text."),
    F("description", "str", "Free text."),
    F("id", "str", "Free text."),
))
_CASE_REQUIRED = tuple(f.key for f in CASE.fields if f.default is REQUIRED)
_CASE_OPTIONAL = tuple(f.key for f in CASE.fields if f.default is not REQUIRED)
_READ_MESSAGES = ReadMessages(read="{source}: cannot read the case file ({reason})",
                              encoding="{source}: not valid JSON (not UTF-8 text at line {line} column {column})",
                              syntax="{source}: not valid JSON ({reason} at line {line} column {column})")
#: Relative asymmetry tolerated in an input covariance before it is rejected (then symmetrised).
SYMMETRY_RTOL = 1e-8


def _case_array(src, data, key):
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (list, int, float)):
        raise PcInputError(f"{src}: {key}: expected numbers ({unit_of(key).label}), got {type(value).__name__}")
    try:
        elements = np.array(value, dtype=object).ravel()
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise PcInputError(f"{src}: {key}: expected numbers ({unit_of(key).label}), got {value!r:.80}") from None
    odd = next((x for x in elements if isinstance(x, bool) or not isinstance(x, (int, float))), None)
    if odd is not None:  # numpy reads "7000" and true as numbers: JSON numbers only
        raise PcInputError(f"{src}: {key}: expected numbers ({unit_of(key).label}), got {odd!r:.40}")
    if key.startswith("cov"):
        if arr.shape not in ((3, 3), (6, 6)):
            raise PcInputError(f"{src}: {key}: expected a 3x3 or 6x6 matrix (m^2), got shape {arr.shape}")
    elif arr.shape != (3,):
        raise PcInputError(f"{src}: {key}: expected 3 numbers ({unit_of(key).label}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PcInputError(f"{src}: {key}: expected finite numbers, got {value!r}")
    if key.startswith("cov"):
        asym = np.max(np.abs(arr - arr.T))
        if asym > SYMMETRY_RTOL * np.max(np.abs(arr)):
            raise PcInputError(f"{src}: {key}: matrix is not symmetric (max |C - C^T| = {asym:.3g} m^2, "
                             f"tolerance {SYMMETRY_RTOL:g} x max|C|)")
        if np.any(np.diag(arr) < 0):
            raise PcInputError(f"{src}: {key}: variances (diagonal) must be >= 0, got {np.diag(arr).tolist()}")
        arr = 0.5 * arr + 0.5 * arr.T  # (not (arr + arr.T) / 2: no overflow near 1e308)
    return arr


def _check_state(src: str, i: str, r_m: np.ndarray, v_mps: np.ndarray) -> None:
    """Object ``i``'s state is an Earth orbiter's in SI: altitude above the sphere of Earth's equatorial radius
    from 100 km to 100,000 km (:mod:`sim.core.plausible`; a position in km is 1000 times too close), a speed of at
    least 100 m/s (a velocity in km/s is 1000 times too slow) and a bound orbit."""
    r_norm_m = math.hypot(*r_m)  # (hypot: no overflow near 1e308)
    alt_m = r_norm_m - EARTH_RE_M
    if not MIN_OBJECT_ALTITUDE_M <= alt_m <= MAX_ALTITUDE_M:
        raise PcInputError(f"{src}: r{i}_m: altitude |r| - Re must be in [{MIN_OBJECT_ALTITUDE_M / 1e3:g}, "
                           f"{MAX_ALTITUDE_M / 1e3:g}] km, got {alt_m / 1e3:.6g} km "
                           "(positions are inertial, in metres)")
    speed = math.hypot(*v_mps)
    if speed < MIN_OBJECT_SPEED_MPS:
        raise PcInputError(f"{src}: v{i}_mps: speed must be >= {MIN_OBJECT_SPEED_MPS:g} m/s for an orbiting object, "
                           f"got {speed:.6g} m/s (velocities are in m/s)")
    if not speed < math.sqrt(2.0 * EARTH_MU_M3PS2 / r_norm_m):
        raise PcInputError(f"{src}: v{i}_mps: speed {speed:.6g} m/s is not bound to the Earth at |r{i}_m| "
                           "(escape): velocities are in m/s")


def _finite_number(x) -> bool:
    """A finite float value (JSON integers beyond the float range are not)."""
    try:
        return bool(np.isfinite(float(x)))
    except OverflowError:
        return False


def _json_safe(x):
    x = float(x)
    return x if np.isfinite(x) else None


def pc_from_case_file(path) -> dict:
    """Pc of the conjunction in a JSON case file (the ``keepsim pc CASE.json`` command).

    The file holds ``{"r1_m": [3], "v1_mps": [3], "cov1_m2": 3x3|6x6, "r2_m", "v2_mps", "cov2_m2",
    "hbr_m": 20.0, "method": "foster"}``; optional ``"cov_frame"`` (``"eci"`` default, or ``"rtn"``: each
    object's own RTN frame, rotated with :func:`cov_rtn_to_eci`), ``"n_samples"`` and ``"seed"`` for
    ``"montecarlo"``. Returns a JSON-ready dict: ``pc`` (``None`` when undefined), ``method``,
    ``miss_distance_m``, ``relative_speed_mps``, ``sigma_major_m``, ``sigma_minor_m``, ``log10_pc``
    (``None`` when Pc is 0 or undefined) and ``status`` (list of flag names); Monte Carlo adds ``ci95``,
    ``hits`` and ``trials``. Raises :class:`PcInputError` (a ``ValueError``), ``"FILE: FIELD: ..."``.
    """
    src = str(path)
    data = read_document(path, json.loads, src, _READ_MESSAGES, PcInputError)
    if not isinstance(data, dict):
        raise PcInputError(f"{src}: expected a JSON object with fields {', '.join(_CASE_REQUIRED)}")
    for key in _CASE_REQUIRED:
        if key not in data:
            raise PcInputError(f"{src}: {key}: missing field (required: {', '.join(_CASE_REQUIRED)})")
    for key in data:
        if key not in _CASE_REQUIRED + _CASE_OPTIONAL:
            raise PcInputError(f"{src}: {key}: unknown field (allowed: {', '.join(_CASE_REQUIRED + _CASE_OPTIONAL)})")
    arr = {k: _case_array(src, data, k) for k in _CASE_REQUIRED if k != "hbr_m"}
    for i in ("1", "2"):
        _check_state(src, i, arr["r" + i + "_m"], arr["v" + i + "_mps"])
    hbr = data["hbr_m"]
    if isinstance(hbr, bool) or not isinstance(hbr, (int, float)) or not _finite_number(hbr) or hbr < 0:
        raise PcInputError(f"{src}: hbr_m: expected a finite hard-body radius >= 0 m, got {hbr!r}")
    method, frame, n_samples, seed = (data.get(k, CASE.field_for(k).default) for k in ("method", "cov_frame",
                                                                                         "n_samples", "seed"))
    if method not in CASE.field_for("method").choices:
        raise PcInputError(f"{src}: method: expected one of {', '.join(METHODS)}, got {method!r}")
    if frame not in CASE.field_for("cov_frame").choices:
        raise PcInputError(f"{src}: cov_frame: expected 'eci' or 'rtn', got {frame!r}")
    for key, val in (("n_samples", n_samples), ("seed", seed)):
        f = CASE.field_for(key)
        if isinstance(val, bool) or not isinstance(val, int) or not f.ge <= val <= f.le:
            raise PcInputError(f"{src}: {key}: expected an integer in [{f.ge}, {f.le}], got {val!r}")
    if frame == "rtn":
        for i in ("1", "2"):
            if np.linalg.norm(np.cross(arr["r" + i + "_m"], arr["v" + i + "_mps"])) == 0:
                raise PcInputError(f"{src}: cov{i}_m2: RTN frame undefined (r{i}_m parallel to v{i}_mps)")
            arr["cov" + i + "_m2"] = cov_rtn_to_eci(arr["cov" + i + "_m2"], arr["r" + i + "_m"],
                                                    arr["v" + i + "_mps"])
    res = probability_of_collision(arr["r1_m"], arr["v1_mps"], arr["cov1_m2"], arr["r2_m"], arr["v2_mps"],
                                   arr["cov2_m2"], float(hbr), method=method, n_samples=n_samples, rng=seed)
    est, plane = res.estimate, res.plane
    pc = _json_safe(est.pc)
    out = {"pc": pc, "method": method, "miss_distance_m": float(plane.miss_distance_m),
           "relative_speed_mps": float(plane.relative_speed_mps),
           "status": PcStatus(int(est.status)).names()}
    if isinstance(est, McResult):
        out.update(ci95=[_json_safe(est.ci_low), _json_safe(est.ci_high)], hits=est.hits, trials=est.trials)
        out["log10_pc"] = None if not pc else float(np.log10(pc))
    else:
        out.update(sigma_major_m=_json_safe(est.sigma_major_m), sigma_minor_m=_json_safe(est.sigma_minor_m))
        out["log10_pc"] = _json_safe(est.log_pc / np.log(10.0)) if pc is not None else None
    return out
