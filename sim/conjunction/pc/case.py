"""The ``keepsim pc CASE.json`` case file: validation of the JSON fields and the JSON-ready Pc report."""

from __future__ import annotations

import json

import numpy as np

from sim.conjunction.pc.encounter import cov_rtn_to_eci
from sim.conjunction.pc.estimate import _METHODS, probability_of_collision
from sim.conjunction.pc.monte_carlo import McResult
from sim.conjunction.pc.plane import PcStatus
from sim.core.errors import KeepsimError
from sim.io.text import TextFileError, read_utf8

__all__ = ["PcInputError", "SYMMETRY_RTOL", "pc_from_case_file"]


class PcInputError(KeepsimError, ValueError):
    """A bad conjunction case file: one line, ``"<file>: <field>: <what is wrong>"``."""


_CASE_REQUIRED = ("r1_m", "v1_mps", "cov1_m2", "r2_m", "v2_mps", "cov2_m2", "hbr_m")
_CASE_OPTIONAL = ("method", "cov_frame", "n_samples", "seed", "comment", "description", "id")
_CASE_UNITS = {"r1_m": "m", "r2_m": "m", "v1_mps": "m/s", "v2_mps": "m/s", "cov1_m2": "m^2", "cov2_m2": "m^2"}
#: Relative asymmetry tolerated in an input covariance before it is rejected (then symmetrised).
SYMMETRY_RTOL = 1e-8


def _case_array(src, data, key):
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (list, int, float)):
        raise PcInputError(f"{src}: {key}: expected numbers ({_CASE_UNITS[key]}), got {type(value).__name__}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise PcInputError(f"{src}: {key}: expected numbers ({_CASE_UNITS[key]}), got {value!r}") from None
    if any(isinstance(x, bool) for x in np.array(value, dtype=object).ravel()):
        raise PcInputError(f"{src}: {key}: expected numbers, got a boolean")
    if key.startswith("cov"):
        if arr.shape not in ((3, 3), (6, 6)):
            raise PcInputError(f"{src}: {key}: expected a 3x3 or 6x6 matrix (m^2), got shape {arr.shape}")
    elif arr.shape != (3,):
        raise PcInputError(f"{src}: {key}: expected 3 numbers ({_CASE_UNITS[key]}), got shape {arr.shape}")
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

    try:
        text = read_utf8(path)
    except TextFileError as exc:
        if exc.line is None:
            raise PcInputError(f"{src}: cannot read the case file ({exc.reason})") from None
        raise PcInputError(f"{src}: not valid JSON (not UTF-8 text at line {exc.line} column {exc.column})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PcInputError(f"{src}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    if not isinstance(data, dict):
        raise PcInputError(f"{src}: expected a JSON object with fields {', '.join(_CASE_REQUIRED)}")
    for key in _CASE_REQUIRED:
        if key not in data:
            raise PcInputError(f"{src}: {key}: missing field (required: {', '.join(_CASE_REQUIRED)})")
    for key in data:
        if key not in _CASE_REQUIRED + _CASE_OPTIONAL:
            raise PcInputError(f"{src}: {key}: unknown field (allowed: {', '.join(_CASE_REQUIRED + _CASE_OPTIONAL)})")
    arr = {k: _case_array(src, data, k) for k in _CASE_REQUIRED if k != "hbr_m"}
    hbr = data["hbr_m"]
    if isinstance(hbr, bool) or not isinstance(hbr, (int, float)) or not _finite_number(hbr) or hbr < 0:
        raise PcInputError(f"{src}: hbr_m: expected a finite hard-body radius >= 0 m, got {hbr!r}")
    method = data.get("method", "foster")
    if method not in _METHODS:
        raise PcInputError(f"{src}: method: expected one of {', '.join(_METHODS)}, got {method!r}")
    frame = data.get("cov_frame", "eci")
    if frame not in ("eci", "rtn"):
        raise PcInputError(f"{src}: cov_frame: expected 'eci' or 'rtn', got {frame!r}")
    n_samples, seed = data.get("n_samples", 1_000_000), data.get("seed", 0)
    for key, val, lo, hi in (("n_samples", n_samples, 1, 10**9), ("seed", seed, 0, 2**63 - 1)):
        if isinstance(val, bool) or not isinstance(val, int) or not lo <= val <= hi:
            raise PcInputError(f"{src}: {key}: expected an integer in [{lo}, {hi}], got {val!r}")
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
