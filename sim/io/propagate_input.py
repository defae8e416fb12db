"""The ``keepsim propagate`` input (JSON) and output (CSV) formats.

Input::

    {"epoch_utc": "2024-01-01T00:00:00Z", "duration_s": 604800, "output_step_s": 60,
     "force_model": {"mu_m3ps2": 3.986004418e14, "re_m": 6378137.0, "j2": 1.08262668e-3,
                     "earth_rotation_radps": 7.292115e-5, "earth_shape": "sphere",
                     "drag": {"atmosphere": {"model": "exponential", "rho0_kgpm3": 3.614e-13,
                                             "h0_m": 700000.0, "scale_height_m": 88667.0}}},
     "satellites": [{"id": "A", "r_eci_m": [x, y, z], "v_eci_mps": [vx, vy, vz],
                     "mass_kg": 100.0, "drag_area_m2": 1.0, "cd": 2.2}]}

``"drag": null`` means no drag. Optional force-model keys: ``j3`` .. ``j6`` (zonals), ``flattening``,
``tol`` (integrator tolerance), ``third_body`` (a list of ``"sun"``, ``"moon"``: their point-mass gravity,
from the analytic VSOP2013/ELP2000 series; default none) and ``srp`` (``true``: solar radiation pressure,
cannonball with the Earth's conical shadow; default ``false``). The Sun and Moon are placed at ``epoch_utc``
plus the output time (UTC, converted to TT with the leap seconds), in the inertial frame of the states (TEME
of ``epoch_utc``, held fixed), and the output is in that same frame. Optional satellite keys for SRP: ``cr``
(radiation-pressure coefficient C_R, dimensionless, > 0, default 1.3) and ``srp_area_m2`` (area facing the
Sun, m^2, >= 0, default the satellite's ``drag_area_m2``); with ``"srp": true`` ``mass_kg`` and one of
``srp_area_m2``/``drag_area_m2`` are required.

Output CSV header ``id,t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps``: one row per satellite per output time from 0 to
``duration_s`` inclusive (the last step may be shorter).

Every problem is reported as one line naming the file and the field, e.g.
``in.json: satellites[2].mass_kg: must be > 0 kg, got -1``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.core.constants import DEFAULT_CR, EarthModel
from sim.core.errors import KeepsimError
from sim.core.time import parse_epoch_utc
from sim.forces.third_body import check_bodies
from sim.io.text import TextFileError, read_utf8
from sim.propagation.numerical import default_tolerance

#: A state below this altitude is rejected as input (it cannot be a satellite), m; and above this one
#: (beyond the Moon: not an Earth satellite, and a sign of a unit mistake), m.
MIN_INPUT_ALTITUDE_M = 100e3
MAX_INPUT_ALTITUDE_M = 1e9

_FORCE_KEYS = {"mu_m3ps2", "re_m", "j2", "earth_rotation_radps", "earth_shape", "drag", "flattening",
               "j3", "j4", "j5", "j6", "tol", "third_body", "srp"}
_TOP_KEYS = {"epoch_utc", "duration_s", "output_step_s", "force_model", "satellites"}
_SAT_KEYS = {"id", "r_eci_m", "v_eci_mps", "mass_kg", "drag_area_m2", "cd", "cr", "srp_area_m2"}
#: Keys users are likely to write with another unit, and the unit keepsim expects.
_UNIT_HINTS = {"duration": "duration_s", "output_step": "output_step_s", "r_eci": "r_eci_m",
               "v_eci": "v_eci_mps", "mass": "mass_kg", "drag_area": "drag_area_m2", "mu": "mu_m3ps2",
               "re": "re_m", "earth_rotation": "earth_rotation_radps", "srp_area": "srp_area_m2"}


class InputError(KeepsimError, ValueError):
    """Bad input file: the message is one line naming the file and the field."""


@dataclass(frozen=True)
class PropagateJob:
    """A validated ``keepsim propagate`` input, in SI."""

    epoch: np.datetime64
    duration_s: float
    output_step_s: float
    earth: EarthModel
    atmosphere_spec: dict | None
    tol: float
    ids: tuple[str, ...]
    state_eci: np.ndarray  # (n, 6)
    mass_kg: np.ndarray
    cd_area_m2: np.ndarray
    third_body: tuple[str, ...] = ()
    srp: bool = False
    cr_area_m2: np.ndarray | None = None  # (n,) C_R times the sunlit area, m^2 (zeros without SRP)

    def output_times_s(self) -> np.ndarray:
        n_steps = math.floor(self.duration_s / self.output_step_s + 1e-9)
        t = np.arange(n_steps + 1) * self.output_step_s
        if self.duration_s - t[-1] > 1e-9 * max(1.0, self.duration_s):
            t = np.append(t, self.duration_s)
        return t


def _unknown(where: str, keys, allowed, src: str) -> None:
    for k in keys:
        if k not in allowed:
            stem = k.rsplit("_", 1)[0] if "_" in k else k
            hint = _UNIT_HINTS.get(stem)
            extra = f" (did you mean {hint!r}? keepsim takes SI units)" if hint and hint != k else ""
            raise InputError(f"{src}: {where}{k}: unknown field{extra}")


def _number(obj: dict, key: str, where: str, src: str, unit: str, *, required=True, default=None,
            lo=None, lo_open=False, hi=None) -> float:
    if key not in obj or obj[key] is None:
        if required:
            raise InputError(f"{src}: {where}{key}: missing required field ({unit})")
        return default
    val = obj[key]
    if isinstance(val, bool) or not isinstance(val, int | float):
        raise InputError(f"{src}: {where}{key}: expected a number ({unit}), got {val!r}")
    try:
        val = float(val)
    except OverflowError:  # a JSON integer beyond the float range
        val = math.inf
    if not math.isfinite(val):
        raise InputError(f"{src}: {where}{key}: must be finite ({unit}), got {obj[key]!r:.40}")
    if lo is not None and (val <= lo if lo_open else val < lo):
        op = ">" if lo_open else ">="
        raise InputError(f"{src}: {where}{key}: must be {op} {lo:g} {unit}, got {val:g}")
    if hi is not None and val > hi:
        raise InputError(f"{src}: {where}{key}: must be <= {hi:g} {unit}, got {val:g}")
    return val


def _vector3(obj: dict, key: str, where: str, src: str, unit: str) -> np.ndarray:
    if key not in obj:
        raise InputError(f"{src}: {where}{key}: missing required field (3 numbers, {unit})")
    val = obj[key]
    if (not isinstance(val, list) or len(val) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in val)):
        raise InputError(f"{src}: {where}{key}: expected a list of 3 numbers ({unit}), got {val!r}")
    try:
        arr = np.array(val, dtype=float)
    except OverflowError:  # a JSON integer beyond the float range
        arr = np.full(3, np.inf)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{src}: {where}{key}: must be finite ({unit})")
    return arr


def parse_propagate_input(data: object, src: str = "<input>") -> PropagateJob:
    """Validate a decoded ``keepsim propagate`` JSON document; raise :class:`InputError` on problems."""

    if not isinstance(data, dict):
        raise InputError(f"{src}: expected a JSON object at the top level")
    _unknown("", data, _TOP_KEYS, src)
    if "epoch_utc" not in data:
        raise InputError(f"{src}: epoch_utc: missing required field (ISO-8601 UTC, e.g. 2024-01-01T00:00:00Z)")
    try:
        epoch = parse_epoch_utc(data["epoch_utc"])
    except ValueError as exc:
        raise InputError(f"{src}: {exc}") from None
    if str(epoch)[:4] != data["epoch_utc"].strip()[:4]:  # datetime64[ns] wraps silently outside its span
        raise InputError(f"{src}: epoch_utc: must be within 1678-2261 (the span of int64 nanoseconds), "
                         f"got {data['epoch_utc']!r}")
    duration = _number(data, "duration_s", "", src, "s", lo=0.0, lo_open=True)
    step = _number(data, "output_step_s", "", src, "s", lo=0.0, lo_open=True)
    if duration / step > 5e7:
        raise InputError(f"{src}: output_step_s: {step:g} s gives more than 5e7 output times over {duration:g} s")
    fm = data.get("force_model")
    if not isinstance(fm, dict):
        raise InputError(f"{src}: force_model: missing required object")
    _unknown("force_model.", fm, _FORCE_KEYS, src)
    w = "force_model."
    shape = fm.get("earth_shape", "sphere")
    if shape not in ("sphere", "ellipsoid"):
        raise InputError(f"{src}: force_model.earth_shape: must be 'sphere' or 'ellipsoid', got {shape!r}")
    zonals = {}
    for n in (3, 4, 5, 6):
        val = _number(fm, f"j{n}", w, src, "dimensionless", required=False)
        if val is not None:
            zonals[n] = val
    defaults = EarthModel()
    earth = EarthModel(
        mu_m3ps2=_number(fm, "mu_m3ps2", w, src, "m^3/s^2", lo=0.0, lo_open=True),
        re_m=_number(fm, "re_m", w, src, "m", lo=1e6, hi=1e8),
        j2=_number(fm, "j2", w, src, "dimensionless", lo=0.0, hi=0.01),
        zonals=zonals,
        rotation_radps=_number(fm, "earth_rotation_radps", w, src, "rad/s", lo=0.0, hi=1e-3),
        flattening=_number(fm, "flattening", w, src, "dimensionless", required=False,
                           default=defaults.flattening, lo=0.0, hi=0.05),
        earth_shape=shape)
    tol = _number(fm, "tol", w, src, "dimensionless", required=False, default=default_tolerance(duration),
                  lo=1e-16, hi=1e-6)
    third_body = fm.get("third_body", [])
    if third_body is None:
        third_body = []
    try:
        third_body = check_bodies(third_body, where="force_model.third_body")
    except ValueError as exc:
        raise InputError(f"{src}: {exc}") from None
    srp = fm.get("srp", False)
    if not isinstance(srp, bool):
        raise InputError(f"{src}: force_model.srp: expected true or false, got {srp!r}")
    if "drag" not in fm:
        raise InputError(f"{src}: force_model.drag: missing required field (an object, or null for no drag)")
    drag = fm["drag"]
    atmosphere_spec = None
    if drag is not None:
        if not isinstance(drag, dict) or set(drag) != {"atmosphere"} or not isinstance(drag["atmosphere"], dict):
            raise InputError(f"{src}: force_model.drag: expected null or {{\"atmosphere\": {{...}}}}")
        atmosphere_spec = dict(drag["atmosphere"])
    sats = data.get("satellites")
    if not isinstance(sats, list) or not sats:
        raise InputError(f"{src}: satellites: expected a non-empty list of satellite objects")
    need = drag is not None
    with np.errstate(over="ignore", invalid="ignore"):  # huge inputs: the checks below name them
        fast = _fast_satellites(sats, earth, need, srp)
        if fast is None:
            fast = _checked_satellites(sats, earth, need, src, srp)
    ids, states, masses, cdas, cras = fast
    return PropagateJob(epoch=epoch, duration_s=duration, output_step_s=step, earth=earth,
                        atmosphere_spec=atmosphere_spec, tol=tol, ids=tuple(ids), state_eci=states,
                        mass_kg=masses, cd_area_m2=cdas, third_body=third_body, srp=srp,
                        cr_area_m2=cras if srp else np.zeros(len(ids)))


def _fast_satellites(sats: list, earth: EarthModel, need_drag: bool, srp: bool = False):
    """Vectorised validation of a well-formed satellite list; None if anything needs a closer look."""
    if srp and not all(type(s) is dict and "mass_kg" in s and ("srp_area_m2" in s or "drag_area_m2" in s)
                       for s in sats):
        return None
    try:
        if not all(type(s) is dict and s.keys() <= _SAT_KEYS for s in sats):
            return None
        ids = [s["id"] for s in sats]
        if not all(type(i) is str and i for i in ids) or len(set(ids)) != len(ids):
            return None
        r = np.array([s["r_eci_m"] for s in sats], dtype=float)
        v = np.array([s["v_eci_mps"] for s in sats], dtype=float)
        if need_drag:
            mass = np.array([s["mass_kg"] for s in sats], dtype=float)
            area = np.array([s["drag_area_m2"] for s in sats], dtype=float)
            cd = np.array([s["cd"] for s in sats], dtype=float)
        else:
            mass = np.array([s.get("mass_kg", 1.0) for s in sats], dtype=float)
            area = np.array([s.get("drag_area_m2", 0.0) for s in sats], dtype=float)
            cd = np.array([s.get("cd", 0.0) for s in sats], dtype=float)
        cr = np.array([s.get("cr", DEFAULT_CR) for s in sats], dtype=float)
        srp_area = np.array([s.get("srp_area_m2", s.get("drag_area_m2", 0.0)) for s in sats], dtype=float)
        if any(type(x) is bool for s in sats for x in (s.get("cr"), s.get("srp_area_m2"))):
            return None
    except (KeyError, TypeError, ValueError, OverflowError):
        return None
    if r.shape != (len(sats), 3) or v.shape != (len(sats), 3):
        return None
    if any(type(x) is bool for s in sats for x in (*s["r_eci_m"], *s["v_eci_mps"])):
        return None
    allv = np.concatenate([r.ravel(), v.ravel(), mass, area, cd, cr, srp_area])
    if (not np.all(np.isfinite(allv)) or np.any(mass <= 0) or np.any(area < 0) or np.any(cd < 0)
            or np.any(cr <= 0) or np.any(srp_area < 0)):
        return None
    rn = np.linalg.norm(r, axis=1)
    if np.any(rn - earth.re_m < MIN_INPUT_ALTITUDE_M) or not np.all(rn - earth.re_m <= MAX_INPUT_ALTITUDE_M):
        return None
    if np.any(0.5 * np.einsum("ij,ij->i", v, v) - earth.mu_m3ps2 / rn >= 0):
        return None
    return ids, np.concatenate([r, v], axis=1), mass, area * cd, cr * srp_area


def _checked_satellites(sats: list, earth: EarthModel, need_drag: bool, src: str, srp: bool = False):
    """Field-by-field validation that names the first bad field."""
    ids, states, masses, cdas, cras = [], [], [], [], []
    for k, sat in enumerate(sats):
        where = f"satellites[{k}]."
        if not isinstance(sat, dict):
            raise InputError(f"{src}: satellites[{k}]: expected an object")
        _unknown(where, sat, _SAT_KEYS, src)
        sid = sat.get("id")
        if not isinstance(sid, str | int) or isinstance(sid, bool) or str(sid) == "":
            raise InputError(f"{src}: {where}id: missing or not a string")
        sid = str(sid)
        if sid in ids:
            raise InputError(f"{src}: {where}id: duplicate satellite id {sid!r}")
        r = _vector3(sat, "r_eci_m", where, src, "m")
        v = _vector3(sat, "v_eci_mps", where, src, "m/s")
        alt = np.linalg.norm(r) - earth.re_m
        if alt < MIN_INPUT_ALTITUDE_M:
            raise InputError(f"{src}: {where}r_eci_m: altitude {alt / 1e3:.1f} km is below "
                             f"{MIN_INPUT_ALTITUDE_M / 1e3:.0f} km (positions are in metres)")
        if not alt <= MAX_INPUT_ALTITUDE_M:
            raise InputError(f"{src}: {where}r_eci_m: altitude {alt / 1e3:.6g} km is above "
                             f"{MAX_INPUT_ALTITUDE_M / 1e3:.0f} km (positions are in metres)")
        speed = np.linalg.norm(v)
        if speed * speed / 2 - earth.mu_m3ps2 / np.linalg.norm(r) >= 0:
            raise InputError(f"{src}: {where}v_eci_mps: speed {speed:.6g} m/s is not bound (escape); "
                             "velocities are in m/s")
        need = need_drag
        mass = _number(sat, "mass_kg", where, src, "kg", required=need or srp, default=1.0, lo=0.0, lo_open=True)
        area = _number(sat, "drag_area_m2", where, src, "m^2", required=need, default=0.0, lo=0.0)
        cd = _number(sat, "cd", where, src, "dimensionless", required=need, default=0.0, lo=0.0)
        cr = _number(sat, "cr", where, src, "dimensionless", required=False, default=DEFAULT_CR, lo=0.0, lo_open=True)
        if srp and sat.get("srp_area_m2") is None and sat.get("drag_area_m2") is None:
            raise InputError(f"{src}: {where}srp_area_m2: missing required field with \"srp\": true "
                             "(m^2; defaults to drag_area_m2 when that is given)")
        srp_area = _number(sat, "srp_area_m2", where, src, "m^2", required=False, default=area, lo=0.0)
        ids.append(sid)
        states.append(np.concatenate([r, v]))
        masses.append(mass)
        cdas.append(area * cd)
        cras.append(cr * srp_area)
    return ids, np.array(states), np.array(masses), np.array(cdas), np.array(cras)


def load_propagate_input(path: str | Path) -> PropagateJob:
    """Read and validate a ``keepsim propagate`` JSON file."""

    p = Path(path)
    try:
        text = read_utf8(p)
    except TextFileError as exc:
        if exc.line is None:
            raise InputError(f"{p}: cannot read input file: {exc.reason}") from None
        raise InputError(f"{p.name}:{exc.line}: invalid JSON: not UTF-8 text (byte {exc.byte})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{p.name}:{exc.lineno}: invalid JSON: {exc.msg}") from None
    return parse_propagate_input(data, p.name)


def _float_column(values: np.ndarray):
    import pyarrow as pa

    arr = np.ascontiguousarray(values, dtype=np.float64)
    return pa.Array.from_buffers(pa.float64(), arr.size, [None, pa.py_buffer(arr)])


def _string_column(labels, repeats: int):
    """Each label repeated ``repeats`` times, built from buffers (``pa.array`` on str would import pandas)."""
    import pyarrow as pa

    enc = [str(x).encode() for x in labels]
    lengths = np.repeat(np.array([len(b) for b in enc], dtype=np.int64), repeats)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    data = b"".join(b * repeats for b in enc)
    return pa.Array.from_buffers(pa.large_string(), lengths.size, [None, pa.py_buffer(offsets), pa.py_buffer(data)])


def write_states_csv(path: str | Path, ids, t_s: np.ndarray, state_eci: np.ndarray) -> None:
    """Write ``id,t_s,x_m,...`` rows (satellite-major) with round-trip float precision.

    The file is written under a temporary name and renamed when complete: a failed write (full disk)
    leaves no partial CSV behind, and raises the ``OSError``.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    n, k, _ = state_eci.shape
    names = ["id", "t_s", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]
    cols = [_string_column(ids, k), _float_column(np.tile(t_s, n))]
    cols += [_float_column(state_eci[:, :, c].reshape(-1)) for c in range(6)]
    table = pa.Table.from_arrays(cols, names=names)
    plain = not any(("," in s or '"' in s or "\n" in s) for s in map(str, ids))
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(b"id,t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps\n")
            pacsv.write_csv(table, fh, write_options=pacsv.WriteOptions(
                include_header=False, quoting_style="none" if plain else "needed"))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise
