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
from sim.io.schema.types import REQUIRED, Field, Section
from sim.io.text import ReadMessages, read_document
from sim.propagation.numerical import default_tolerance

#: A state below this altitude is rejected as input (it cannot be a satellite), m; and above this one
#: (beyond the Moon: not an Earth satellite, and a sign of a unit mistake), m.
MIN_INPUT_ALTITUDE_M = 100e3
MAX_INPUT_ALTITUDE_M = 1e9

F = Field
#: The keys of the document, of its ``force_model`` object and of each satellite (units from the key names; the
#: bounds, in SI, are those the readers below check; ``tol`` defaults to :func:`default_tolerance` of the
#: duration, ``srp_area_m2`` to ``drag_area_m2``, and the drag keys are required only with drag).
TOP = Section("", "The propagation request.", (
    F("epoch_utc", "epoch", "Epoch of the states and time origin of the output.", REQUIRED),
    F("duration_s", "float", "Span of the output.", REQUIRED, gt=0.0),
    F("output_step_s", "float", "Step of the output times.", REQUIRED, gt=0.0),
))
FORCE_MODEL = Section("force_model", "The Earth model and the forces.", (
    F("mu_m3ps2", "float", "Earth's gravitational parameter.", REQUIRED, gt=0.0),
    F("re_m", "float", "Earth's equatorial radius.", REQUIRED, ge=1e6, le=1e8),
    F("j2", "float", "J2 zonal coefficient.", REQUIRED, ge=0.0, le=0.01),
    *(F(f"j{n}", "float", f"J{n} zonal coefficient.") for n in (3, 4, 5, 6)),
    F("earth_rotation_radps", "float", "Earth's rotation rate.", REQUIRED, ge=0.0, le=1e-3),
    F("flattening", "float", "Ellipsoid flattening.", EarthModel().flattening, ge=0.0, le=0.05),
    F("earth_shape", "str", "Altitude above a sphere or the ellipsoid.", "sphere", choices=("sphere", "ellipsoid")),
    F("tol", "float", "Integrator tolerance.", None, ge=1e-16, le=1e-6),
    F("third_body", "strs", "Third bodies whose point-mass gravity acts.", (), choices=("sun", "moon")),
    F("srp", "bool", "Solar radiation pressure on.", False),
))
SATELLITE = Section("satellites", "One satellite.", (
    F("id", "str", "Satellite id, unique in the document.", REQUIRED),
    F("r_eci_m", "floats", "Position in the inertial frame.", REQUIRED, length=3),
    F("v_eci_mps", "floats", "Velocity in the inertial frame.", REQUIRED, length=3),
    F("mass_kg", "float", "Mass.", 1.0, gt=0.0),
    F("drag_area_m2", "float", "Cross-section area facing the flow.", 0.0, ge=0.0),
    F("cd", "float", "Drag coefficient.", 0.0, ge=0.0),
    F("cr", "float", "Radiation-pressure coefficient.", DEFAULT_CR, gt=0.0),
    F("srp_area_m2", "float", "Cross-section area facing the Sun.", None, ge=0.0),
), array=True)
_TOP_KEYS = {f.key for f in TOP.fields} | {"force_model", "satellites"}
_FORCE_KEYS = {f.key for f in FORCE_MODEL.fields} | {"drag"}
_SAT_KEYS = {f.key for f in SATELLITE.fields}
#: Keys users are likely to write with another unit, and the unit keepsim expects.
_UNIT_HINTS = {"duration": "duration_s", "output_step": "output_step_s", "r_eci": "r_eci_m",
               "v_eci": "v_eci_mps", "mass": "mass_kg", "drag_area": "drag_area_m2", "mu": "mu_m3ps2",
               "re": "re_m", "earth_rotation": "earth_rotation_radps", "srp_area": "srp_area_m2"}


class InputError(KeepsimError, ValueError):
    """Bad input file: the message is one line naming the file and the field."""


_READ_MESSAGES = ReadMessages(read="{path}: cannot read input file: {reason}",
                              encoding="{source}:{line}: invalid JSON: not UTF-8 text (byte {byte})",
                              syntax="{source}:{line}: invalid JSON: {reason}")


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


def _number(obj: dict, sec: Section, key: str, where: str, src: str, *, required: bool | None = None,
            default=None) -> float:
    """The number ``obj[key]`` checked against its field ``f`` of ``sec``; absent: an error if ``required``
    (default: ``f`` has no default), else ``default`` (default: ``f``'s)."""
    f = sec.field_for(key)
    unit = f.unit.label or "dimensionless"
    lo, lo_open, hi = (f.gt, True, f.le) if f.gt is not None else (f.ge, False, f.le)
    if key not in obj or obj[key] is None:
        if f.default is REQUIRED if required is None else required:
            raise InputError(f"{src}: {where}{key}: missing required field ({unit})")
        return f.default if default is None else default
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


def _vector3(obj: dict, sec: Section, key: str, where: str, src: str) -> np.ndarray:
    unit = sec.field_for(key).unit.label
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
    duration = _number(data, TOP, "duration_s", "", src)
    step = _number(data, TOP, "output_step_s", "", src)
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
        val = _number(fm, FORCE_MODEL, f"j{n}", w, src)
        if val is not None:
            zonals[n] = val
    earth = EarthModel(
        mu_m3ps2=_number(fm, FORCE_MODEL, "mu_m3ps2", w, src), re_m=_number(fm, FORCE_MODEL, "re_m", w, src),
        j2=_number(fm, FORCE_MODEL, "j2", w, src), zonals=zonals,
        rotation_radps=_number(fm, FORCE_MODEL, "earth_rotation_radps", w, src),
        flattening=_number(fm, FORCE_MODEL, "flattening", w, src), earth_shape=shape)
    tol = _number(fm, FORCE_MODEL, "tol", w, src, default=default_tolerance(duration))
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
        r = _vector3(sat, SATELLITE, "r_eci_m", where, src)
        v = _vector3(sat, SATELLITE, "v_eci_mps", where, src)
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
        mass = _number(sat, SATELLITE, "mass_kg", where, src, required=need or srp)
        area = _number(sat, SATELLITE, "drag_area_m2", where, src, required=need)
        cd = _number(sat, SATELLITE, "cd", where, src, required=need)
        cr = _number(sat, SATELLITE, "cr", where, src)
        if srp and sat.get("srp_area_m2") is None and sat.get("drag_area_m2") is None:
            raise InputError(f"{src}: {where}srp_area_m2: missing required field with \"srp\": true "
                             "(m^2; defaults to drag_area_m2 when that is given)")
        srp_area = _number(sat, SATELLITE, "srp_area_m2", where, src, default=area)
        ids.append(sid)
        states.append(np.concatenate([r, v]))
        masses.append(mass)
        cdas.append(area * cd)
        cras.append(cr * srp_area)
    return ids, np.array(states), np.array(masses), np.array(cdas), np.array(cras)


def load_propagate_input(path: str | Path) -> PropagateJob:
    """Read and validate a ``keepsim propagate`` JSON file."""

    p = Path(path)
    return parse_propagate_input(read_document(p, json.loads, p.name, _READ_MESSAGES, InputError), p.name)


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
