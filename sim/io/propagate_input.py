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

Bounds (SI; a value outside is refused with the reason, usually a unit mistake): ``epoch_utc`` in UTC with a
trailing ``Z`` (``+00:00`` also accepted; without it the time zone is a guess); ``duration_s`` up to 100 Julian years
(the scenario's limit); satellites x output times at most :data:`MAX_OUTPUT_ROWS` (2e7 rows: about 2.4 GB of CSV
and 3 GB of memory; the message gives the estimate); ``mu_m3ps2``, ``re_m``, ``j2``, ``j3`` .. ``j6``,
``earth_rotation_radps``, ``mass_kg`` and the areas within their plausible ranges
(:data:`sim.core.plausible.PLAUSIBLE`); every number a JSON number (``"100"`` is refused). Each state is an Earth
orbit: altitude from 100 km (:data:`MIN_INPUT_ALTITUDE_M`) to 100,000 km, bound (below the escape speed), not
radial (``v_eci_mps`` parallel to ``r_eci_m``), and its osculating perigee ``a (1 - e) - Re`` at or above 100 km
(velocities are in m/s: one in km/s gives a perigee deep inside the Earth). The exponential atmosphere's keys are
bounded by :func:`sim.forces.atmosphere.make_atmosphere`.

Output CSV header ``id,t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps``: one row per satellite per output time from 0 to
``duration_s`` inclusive (the last step may be shorter), satellite after satellite. Surface stop: a satellite whose
altitude (above the sphere or the ellipsoid of ``earth_shape``) falls below 100 km (:data:`MIN_INPUT_ALTITUDE_M`,
the re-entry altitude) is stopped there rather than propagated through the Earth: its rows end at the last output
time above it, and stderr gets one line per re-entered satellite with the time it was found below. The altitude is
checked after each integration segment, at its output times and its end (segments end at output times, density-fit
refreshes, and under drag before any satellite decays by more than 2.5 km at its current rate:
:func:`sim.propagation.fleet.propagate_states`), so a perigee that dips below 100 km between two output times of a
drag-free propagation is not seen.

Every problem is reported as one line naming the file and the field, e.g.
``in.json: satellites[2].mass_kg: must be in [0.001, 1e+06] kg, got -1 (chipsats weigh a few grams, the ISS 4.2e5 kg)``.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.core.constants import DEFAULT_CR, JULIAN_YEAR_S, EarthModel
from sim.core.errors import KeepsimError
from sim.core.plausible import MAX_ALTITUDE_M, MIN_OBJECT_ALTITUDE_M, MIN_OBJECT_SPEED_MPS, PLAUSIBLE
from sim.core.time import parse_epoch_utc
from sim.forces.third_body import check_bodies
from sim.io.schema.types import REQUIRED, Field, Section
from sim.io.text import ReadMessages, read_document
from sim.propagation.numerical import default_tolerance

#: The re-entry altitude, m: a state or an osculating perigee below it is rejected as input (it cannot be a
#: satellite), and a satellite that falls below it is stopped there (the surface stop).
MIN_INPUT_ALTITUDE_M = MIN_OBJECT_ALTITUDE_M
#: A state above this altitude is rejected (not an Earth satellite keepsim models; a sign of a unit mistake), m.
MAX_INPUT_ALTITUDE_M = MAX_ALTITUDE_M
#: Longest ``duration_s``: the scenario's limit (``duration_days``), s.
MAX_DURATION_S = 100 * JULIAN_YEAR_S
#: Most output rows (satellites x output times): about 2.4 GB of CSV and 3 GB of memory (measured: ~130 bytes
#: of memory per row, the state array and the CSV columns).
MAX_OUTPUT_ROWS = 20_000_000
#: Bytes of one CSV row besides the id (measured: 110 to 125 for a LEO state at round-trip precision).
CSV_ROW_BYTES = 120
#: A speed below this is taken as a velocity written in km/s, m/s.
SLOW_SPEED_MPS = MIN_OBJECT_SPEED_MPS
#: ``|r x v| <= PARALLEL_SIN |r| |v|``: the velocity is radial, there is no orbit.
PARALLEL_SIN = 1e-10

F = Field
#: The keys of the document, of its ``force_model`` object and of each satellite (units from the key names; the
#: bounds, in SI, are those the readers below check; ``tol`` defaults to :func:`default_tolerance` of the
#: duration, ``srp_area_m2`` to ``drag_area_m2``, and the drag keys are required only with drag).
TOP = Section("", "The propagation request.", (
    F("epoch_utc", "epoch", "Epoch of the states and time origin of the output (UTC, trailing Z).", REQUIRED),
    F("duration_s", "float", "Span of the output.", REQUIRED, gt=0.0, le=MAX_DURATION_S,
      why="100 Julian years, the scenario's limit"),
    F("output_step_s", "float", "Step of the output times.", REQUIRED, gt=0.0),
))
FORCE_MODEL = Section("force_model", "The Earth model and the forces.", (
    F("mu_m3ps2", "float", "Earth's gravitational parameter.", REQUIRED, **PLAUSIBLE["mu_m3ps2"].bounds()),
    F("re_m", "float", "Earth's equatorial radius.", REQUIRED, **PLAUSIBLE["re_m"].bounds()),
    F("j2", "float", "J2 zonal coefficient.", REQUIRED, **PLAUSIBLE["j2"].bounds()),
    *(F(f"j{n}", "float", f"J{n} zonal coefficient.", **PLAUSIBLE["zonal"].bounds()) for n in (3, 4, 5, 6)),
    F("earth_rotation_radps", "float", "Earth's rotation rate.", REQUIRED,
      **PLAUSIBLE["earth_rotation_radps"].bounds()),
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
    F("mass_kg", "float", "Mass.", 1.0, **PLAUSIBLE["mass_kg"].bounds()),
    F("drag_area_m2", "float", "Cross-section area facing the flow.", 0.0, **PLAUSIBLE["area_m2"].bounds()),
    F("cd", "float", "Drag coefficient.", 0.0, ge=0.0),
    F("cr", "float", "Radiation-pressure coefficient.", DEFAULT_CR, gt=0.0),
    F("srp_area_m2", "float", "Cross-section area facing the Sun.", None, **PLAUSIBLE["area_m2"].bounds()),
), array=True)
_TOP_KEYS = {f.key for f in TOP.fields} | {"force_model", "satellites"}
_FORCE_KEYS = {f.key for f in FORCE_MODEL.fields} | {"drag"}
_SAT_KEYS = {f.key for f in SATELLITE.fields}
#: The satellite keys that hold one number, and the JSON types a number may have (``bool`` is not one).
_SAT_NUMBERS = tuple(f.key for f in SATELLITE.fields if f.kind == "float")
_NUMBER_TYPES = {int, float}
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
        """0, ``output_step_s``, ... and ``duration_s`` (a shorter last step when it is not a multiple), s."""
        n_steps = self._n_steps()
        t = np.arange(n_steps + 1) * self.output_step_s
        if self._short_last_step(n_steps):
            t = np.append(t, self.duration_s)
        return t

    def n_output_times(self) -> int:
        """``len(self.output_times_s())``, without building the array."""
        n_steps = self._n_steps()
        return n_steps + 1 + int(self._short_last_step(n_steps))

    def _n_steps(self) -> int:
        return math.floor(self.duration_s / self.output_step_s + 1e-9)

    def _short_last_step(self, n_steps: int) -> bool:
        return self.duration_s - n_steps * self.output_step_s > 1e-9 * max(1.0, self.duration_s)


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
    if not f.admits(val):
        why = f" ({f.why})" if f.why else ""
        raise InputError(f"{src}: {where}{key}: {_bounds_text(f, unit)}, got {val:g}{why}")
    return val


def _bounds_text(f: Field, unit: str) -> str:
    """``"must be in [lo, hi] unit"`` (``(`` for an open bound), or ``"must be > lo unit"`` with one bound."""
    return f"{f.bounds_text(number='{:g}'.format)} {unit}"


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
    epoch = _epoch(data, src)
    duration = _number(data, TOP, "duration_s", "", src)
    step = _number(data, TOP, "output_step_s", "", src)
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
    job = PropagateJob(epoch=epoch, duration_s=duration, output_step_s=step, earth=earth,
                       atmosphere_spec=atmosphere_spec, tol=tol, ids=tuple(ids), state_eci=states,
                       mass_kg=masses, cd_area_m2=cdas, third_body=third_body, srp=srp,
                       cr_area_m2=cras if srp else np.zeros(len(ids)))
    _check_output_size(job, src)
    return job


def _epoch(data: dict, src: str) -> np.datetime64:
    """``epoch_utc``: an ISO-8601 epoch with its UTC explicit (``Z`` or ``+00:00``, :func:`parse_epoch_utc`), within
    datetime64[ns]."""
    example = "ISO-8601 UTC with a trailing Z, e.g. 2024-01-01T00:00:00Z"
    if "epoch_utc" not in data:
        raise InputError(f"{src}: epoch_utc: missing required field ({example})")
    raw = data["epoch_utc"]
    try:
        epoch = parse_epoch_utc(raw)
    except ValueError as exc:
        raise InputError(f"{src}: {exc}") from None
    if str(epoch)[:4] != raw.strip()[:4]:  # datetime64[ns] wraps silently outside its span
        raise InputError(f"{src}: epoch_utc: must be within 1678-2261 (the span of int64 nanoseconds), got {raw!r}")
    return epoch


def _check_output_size(job: PropagateJob, src: str) -> None:
    """Refuse more than :data:`MAX_OUTPUT_ROWS` output rows, with the estimated CSV size."""
    ratio = job.duration_s / job.output_step_s  # up to inf for a tiny step: estimate before counting
    n_times = job.n_output_times() if ratio <= MAX_OUTPUT_ROWS else ratio + 1.0
    rows = n_times * len(job.ids)
    if rows <= MAX_OUTPUT_ROWS:
        return
    id_bytes = sum(len(i.encode()) + 1 for i in job.ids) / len(job.ids)
    size_gb = rows * (CSV_ROW_BYTES + id_bytes) / 1e9
    sats = f"{len(job.ids)} satellite" + ("s" if len(job.ids) > 1 else "")
    raise InputError(f"{src}: output_step_s: {sats} x {n_times:.4g} output times "
                     f"= {rows:.3g} rows (a CSV of about {size_gb:.3g} GB) is above the bound of "
                     f"{MAX_OUTPUT_ROWS:.3g} rows; use a longer output_step_s, a shorter duration_s or fewer "
                     "satellites")


def _fast_satellites(sats: list, earth: EarthModel, need_drag: bool, srp: bool = False):
    """Vectorised validation of a well-formed satellite list; None if anything needs a closer look."""
    if srp and not all(type(s) is dict and "mass_kg" in s and ("srp_area_m2" in s or "drag_area_m2" in s)
                       for s in sats):
        return None
    try:
        if not all(type(s) is dict and s.keys() <= _SAT_KEYS for s in sats) or not _plain_numbers(sats):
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
    except (KeyError, TypeError, ValueError, OverflowError):
        return None
    if r.shape != (len(sats), 3) or v.shape != (len(sats), 3):
        return None
    if not np.all(np.isfinite(np.concatenate([r.ravel(), v.ravel()]))):
        return None
    columns = {"mass_kg": mass, "drag_area_m2": area, "cd": cd, "cr": cr, "srp_area_m2": srp_area}
    if not all(_admitted(SATELLITE.field_for(key), x) for key, x in columns.items()):
        return None
    orbit = _Orbit(r, v, earth)
    alt = orbit.altitude_m
    if (np.any(alt < MIN_INPUT_ALTITUDE_M) or not np.all(alt <= MAX_INPUT_ALTITUDE_M) or np.any(orbit.energy_m2ps2 >= 0)
            or np.any(orbit.radial()) or np.any(orbit.perigee_altitude_m() < MIN_INPUT_ALTITUDE_M)):
        return None
    return ids, np.concatenate([r, v], axis=1), mass, area * cd, cr * srp_area


def _admitted(f: Field, x: np.ndarray) -> bool:
    """Every element of ``x`` finite and within ``f``'s bounds (the bounds are an interval: its ends suffice)."""
    return bool(np.all(np.isfinite(x))) and f.admits(float(x.min())) and f.admits(float(x.max()))


def _plain_numbers(sats: list) -> bool:
    """Whether every number of every satellite, each element of ``r_eci_m`` and ``v_eci_mps`` included, is a JSON
    number (not a string, a boolean, a list or null): else the field-by-field path names the field."""
    vectors = itertools.chain.from_iterable(s[k] for s in sats for k in ("r_eci_m", "v_eci_mps"))
    scalars = (s[k] for k in _SAT_NUMBERS for s in sats if k in s)
    try:
        types = set(map(type, vectors)) | set(map(type, scalars))
    except (KeyError, TypeError):  # a vector missing or not a list: the field path says which
        return False
    return types <= _NUMBER_TYPES


class _Orbit:
    """The osculating orbit of states ``r_eci_m``, ``v_eci_mps`` ((n, 3) or (3,), m and m/s): what the input checks
    need (altitude, specific energy, angular momentum, perigee)."""

    def __init__(self, r_eci_m: np.ndarray, v_eci_mps: np.ndarray, earth: EarthModel) -> None:
        self.earth = earth
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):  # r = 0, huge v: the checks name them
            self._elements(np.asarray(r_eci_m, dtype=float), np.asarray(v_eci_mps, dtype=float), earth)

    def _elements(self, r_eci_m: np.ndarray, v_eci_mps: np.ndarray, earth: EarthModel) -> None:
        self.r_m = np.linalg.norm(r_eci_m, axis=-1)
        self.speed_mps = np.linalg.norm(v_eci_mps, axis=-1)
        self.h_m2ps = np.linalg.norm(np.cross(r_eci_m, v_eci_mps), axis=-1)
        self.altitude_m = self.r_m - earth.re_m
        self.energy_m2ps2 = 0.5 * self.speed_mps ** 2 - earth.mu_m3ps2 / self.r_m

    def radial(self) -> np.ndarray:
        """Velocity parallel to the position (zero angular momentum, a non-zero speed)."""
        return (self.h_m2ps <= PARALLEL_SIN * self.r_m * self.speed_mps) & (self.speed_mps > 0)

    def perigee_altitude_m(self) -> np.ndarray:
        """``a (1 - e) - Re``, written ``h^2 / (mu (1 + e)) - Re`` (no cancellation near e = 1), m; bound orbits."""
        mu = self.earth.mu_m3ps2
        e = np.sqrt(np.maximum(0.0, 1.0 + 2.0 * self.energy_m2ps2 * self.h_m2ps ** 2 / mu ** 2))
        return self.h_m2ps ** 2 / (mu * (1.0 + e)) - self.earth.re_m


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
        _check_orbit(_Orbit(r, v, earth), f"{src}: {where}")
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


def _check_orbit(orbit: _Orbit, where: str) -> None:
    """One satellite's state (``where``: ``"in.json: satellites[k]."``): altitude, bound, not radial, perigee."""
    alt, speed = float(orbit.altitude_m), float(orbit.speed_mps)
    if alt < MIN_INPUT_ALTITUDE_M:
        raise InputError(f"{where}r_eci_m: altitude {alt / 1e3:.1f} km is below "
                         f"{MIN_INPUT_ALTITUDE_M / 1e3:.0f} km (positions are in metres)")
    if not alt <= MAX_INPUT_ALTITUDE_M:
        raise InputError(f"{where}r_eci_m: altitude {alt / 1e3:.6g} km is above "
                         f"{MAX_INPUT_ALTITUDE_M / 1e3:.0f} km (positions are in metres)")
    if orbit.energy_m2ps2 >= 0:
        raise InputError(f"{where}v_eci_mps: speed {speed:.6g} m/s is not bound (escape); velocities are in m/s")
    slow = speed < SLOW_SPEED_MPS
    if orbit.radial() and not slow:
        raise InputError(f"{where}v_eci_mps: parallel to r_eci_m: zero angular momentum (a fall, not an orbit)")
    perigee = float(orbit.perigee_altitude_m())
    if perigee < MIN_INPUT_ALTITUDE_M:
        hint = f"; velocities are in m/s, this speed is {speed:.4g} m/s (km/s?)" if slow else ""
        raise InputError(f"{where}v_eci_mps: the orbit's perigee altitude {perigee / 1e3:.1f} km is below "
                         f"{MIN_INPUT_ALTITUDE_M / 1e3:.0f} km, the re-entry altitude{hint}")


def load_propagate_input(path: str | Path) -> PropagateJob:
    """Read and validate a ``keepsim propagate`` JSON file."""

    p = Path(path)
    return parse_propagate_input(read_document(p, json.loads, p.name, _READ_MESSAGES, InputError), p.name)


def _float_column(values: np.ndarray):
    import pyarrow as pa

    arr = np.ascontiguousarray(values, dtype=np.float64)
    return pa.Array.from_buffers(pa.float64(), arr.size, [None, pa.py_buffer(arr)])


def _string_column(labels, repeats: np.ndarray):
    """Label ``i`` repeated ``repeats[i]`` times, built from buffers (``pa.array`` on str would import pandas)."""
    import pyarrow as pa

    enc = [str(x).encode() for x in labels]
    lengths = np.repeat(np.array([len(b) for b in enc], dtype=np.int64), repeats)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    data = b"".join(b * int(r) for b, r in zip(enc, repeats, strict=True))
    return pa.Array.from_buffers(pa.large_string(), lengths.size, [None, pa.py_buffer(offsets), pa.py_buffer(data)])


def write_states_csv(path: str | Path, ids, t_s: np.ndarray, state_eci: np.ndarray,
                     n_rows: np.ndarray | None = None) -> None:
    """Write ``id,t_s,x_m,...`` rows (satellite-major) with round-trip float precision.

    ``state_eci`` is (n, k, 6) at ``t_s`` (k,); ``n_rows`` (n,), if given, the number of leading output times
    written for each satellite (the surface stop ends a re-entered satellite's rows), else all ``k``.
    The file is written under a temporary name and renamed when complete: a failed write (full disk)
    leaves no partial CSV behind, and raises the ``OSError``.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    n, k, _ = state_eci.shape
    names = ["id", "t_s", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]
    if n_rows is None or np.all(n_rows == k):
        repeats, t_col = np.full(n, k), np.tile(t_s, n)
        columns = [state_eci[:, :, c].reshape(-1) for c in range(6)]
    else:
        kept = np.arange(k) < np.asarray(n_rows)[:, None]  # (n, k)
        repeats, t_col = kept.sum(axis=1), np.broadcast_to(t_s, (n, k))[kept]
        columns = [state_eci[:, :, c][kept] for c in range(6)]
    cols = [_string_column(ids, repeats), _float_column(t_col)] + [_float_column(x) for x in columns]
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
