"""Build an atmosphere model (and its solar-activity source): from a validated scenario, or from a plain dict.

A scenario's ``[force_model]`` is validated once, at load (:mod:`sim.io.schema.fields`); its record goes to
:func:`atmosphere_from_settings` as it is. A plain dict (the ``keepsim propagate`` JSON input) is validated here,
by :func:`make_atmosphere`.

Accepted specs (keys carry their unit; every key not listed is an error)::

    {"model": "exponential", "rho0_kgpm3": 3.614e-14, "h0_m": 700e3, "scale_height_m": 88667.0}
    {"model": "vallado"}
    {"model": "nrlmsis", "f107_sfu": 150, "f107a_sfu": 150, "ap": 15}          # constant inputs
    {"model": "nrlmsis", "solar_activity": {...}}                              # see below
        optional: "band_inclination_deg" (0..180, orbit-band mean instead of the global mean),
                  "refresh_s" (divides 86400, default 10800), "ut_samples" (default 1),
                  "version" (2.1 default, 2.0, 0), "f107_previous_day" (default true)

    solar_activity:
    {"kind": "constant", "f107_sfu": 150, "f107a_sfu": 150, "ap": 15}
    {"kind": "table", "file": "sw.csv", "layout": "auto" | "keepsim" | "celestrak"}
    {"kind": "cycle", "f107_min_sfu": 70, "f107_max_sfu": 180, "cycle_period_s": 11 * 365.25 * 86400,
     "cycle_min_epoch_utc": "2019-12-01T00:00:00Z", "ap": 15}                    # all optional
        ("ap": constant Ap; or "ap_min"/"ap_max": Ap following the cycle shape)

The exponential model's keys must be plausible (:data:`sim.core.plausible.PLAUSIBLE`): ``h0_m`` from 0 to
2,000 km, ``scale_height_m`` from 1 to 2,000 km, and ``rho0_kgpm3`` within a factor 100 of Vallado's table 8-4
at ``h0_m`` (:func:`sim.forces.atmosphere.exponential.implausible_density`): outside, the value is far more
likely written in another unit (km, g/cm^3) than a model of the Earth's atmosphere.

Relative table paths are resolved against ``base_dir`` (the scenario file's folder) when given,
else the working directory. Errors are :class:`sim.core.errors.ConfigError` (a ``ValueError``) with one
line naming the field path, the unit and the value,
``drag.atmosphere.rho0_kgpm3: must be > 0 kg/m^3, got -1``, prefixed by ``source_name: `` when a
source name other than the default ``<input>`` is given. Errors inside a table file name the
file, line and column instead.

Example
-------
>>> atm = make_atmosphere({"model": "vallado"}, np.datetime64("2026-01-01T00:00:00"))
>>> atm.name
'vallado'
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path
from typing import Protocol

import numpy as np

from sim.core.errors import ConfigError
from sim.core.plausible import implausible
from sim.core.time import parse_epoch_utc
from sim.forces.atmosphere.base import Atmosphere
from sim.forces.atmosphere.exponential import ExponentialAtmosphere, implausible_density
from sim.forces.atmosphere.nrlmsis import MSIS_VERSIONS, NrlmsisAtmosphere
from sim.forces.atmosphere.vallado import ValladoAtmosphere
from sim.forces.solar_activity import (
    AP_MAX,
    DEFAULT_AP,
    DEFAULT_CYCLE_MINIMUM_UTC,
    DEFAULT_CYCLE_PERIOD_S,
    DEFAULT_F107_MAX_SFU,
    DEFAULT_F107_MIN_SFU,
    MIN_CYCLE_PERIOD_S,
    ConstantSolarActivity,
    SolarActivitySource,
    SolarCycleActivity,
    TableSolarActivity,
)

_NRLMSIS_CONSTANT_KEYS = ("f107_sfu", "f107a_sfu", "ap")
#: The source name that adds no prefix to messages.
DEFAULT_SOURCE_NAME = "<input>"


class _Spec:
    """A dict being read, with the field path and input name for error messages."""

    def __init__(self, spec, path: str, source_name: str) -> None:
        self.path, self.source_name = path, source_name
        if not isinstance(spec, dict):
            self.fail("", f"must be a table/dict, got {type(spec).__name__}")
        self.spec = spec

    def fail(self, key: str, message: str):
        where = f"{self.path}.{key}" if key else self.path
        prefix = "" if self.source_name in ("", DEFAULT_SOURCE_NAME) else f"{self.source_name}: "
        raise ConfigError(prefix + where, message)

    def check_keys(self, allowed) -> None:
        unknown = sorted(set(self.spec) - set(allowed))
        if unknown:
            self.fail(unknown[0], f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def has(self, key: str) -> bool:
        return key in self.spec

    def number(self, key: str, unit: str, default=None, *, lo=None, hi=None, lo_open=False,
               required=False) -> float:
        if key not in self.spec:
            if required or default is None:
                self.fail(key, f"missing (a number in {unit})")
            return float(default)
        v = self.spec[key]
        if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            self.fail(key, f"must be a finite number in {unit}, got {v!r}")
        v = float(v)
        if lo is not None and (v <= lo if lo_open else v < lo):
            rng = f"> {lo:g}" if lo_open else f">= {lo:g}"
            self.fail(key, f"must be {rng} {unit}, got {v:g}")
        if hi is not None and v > hi:
            self.fail(key, f"must be <= {hi:g} {unit}, got {v:g}")
        return v

    def plausible(self, key: str, value_si: float, name: str) -> float:
        """``value_si`` if it is within ``PLAUSIBLE[name]``, else fail on ``key`` with the range and the reason."""
        tail = implausible(name, value_si)
        if tail is not None:
            self.fail(key, tail)
        return value_si

    def integer(self, key: str, default: int, lo: int) -> int:
        v = self.spec.get(key, default)
        if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Integral) or v < lo:
            self.fail(key, f"must be an integer >= {lo}, got {v!r}")
        return int(v)

    def text(self, key: str, default=None, choices=None) -> str:
        v = self.spec.get(key, default)
        if v is None:
            self.fail(key, "missing (a string)")
        if not isinstance(v, str) or (choices is not None and v not in choices):
            want = f"one of {', '.join(map(repr, choices))}" if choices else "a string"
            self.fail(key, f"must be {want}, got {v!r}")
        return v

    def boolean(self, key: str, default: bool) -> bool:
        v = self.spec.get(key, default)
        if not isinstance(v, bool):
            self.fail(key, f"must be true or false, got {v!r}")
        return v


def _utc(spec: _Spec, key: str, default: str) -> np.datetime64:
    value = spec.spec.get(key, default)
    if isinstance(value, np.datetime64):
        return np.datetime64(value, "ns")
    if not isinstance(value, str):
        spec.fail(key, f"must be a UTC epoch like 2019-12-01T00:00:00Z, got {value!r}")
    try:
        return parse_epoch_utc(value)
    except ValueError:
        spec.fail(key, f"must be a UTC epoch like 2019-12-01T00:00:00Z, got {value!r}")


def make_solar_activity(spec: dict, epoch: np.datetime64, source_name: str = DEFAULT_SOURCE_NAME,
                        path: str = "drag.atmosphere.solar_activity",
                        base_dir: str | Path | None = None) -> SolarActivitySource:
    """Build a solar-activity source from ``{"kind": "constant" | "table" | "cycle", ...}``."""
    s = _Spec(spec, path, source_name)
    kind = s.text("kind", choices=("constant", "table", "cycle"))
    if kind == "constant":
        s.check_keys(("kind",) + _NRLMSIS_CONSTANT_KEYS)
        return _constant(s)
    if kind == "table":
        s.check_keys(("kind", "file", "layout"))
        file = Path(s.text("file"))
        if not file.is_absolute() and base_dir is not None:
            file = Path(base_dir) / file
        layout = s.text("layout", "auto", choices=("auto", "keepsim", "celestrak"))
        if not file.is_file():
            s.fail("file", f"no such file: {str(file)!r}")
        return TableSolarActivity.from_csv(file, epoch, layout)
    s.check_keys(("kind", "f107_min_sfu", "f107_max_sfu", "cycle_period_s", "cycle_min_epoch_utc", "ap",
                  "ap_min", "ap_max"))
    fmin = s.number("f107_min_sfu", "sfu", DEFAULT_F107_MIN_SFU, lo=0.0, lo_open=True)
    fmax = s.number("f107_max_sfu", "sfu", DEFAULT_F107_MAX_SFU, lo=fmin)
    period_s = s.number("cycle_period_s", "s", DEFAULT_CYCLE_PERIOD_S, lo=MIN_CYCLE_PERIOD_S)
    if s.has("ap") and (s.has("ap_min") or s.has("ap_max")):
        s.fail("ap", "give either ap (constant) or ap_min/ap_max, not both")
    ap = s.number("ap", "(Ap index)", DEFAULT_AP, lo=0.0, hi=AP_MAX)
    ap_min = s.number("ap_min", "(Ap index)", ap, lo=0.0, hi=AP_MAX)
    ap_max = s.number("ap_max", "(Ap index)", ap, lo=0.0, hi=AP_MAX)
    return SolarCycleActivity(epoch, fmin, fmax, period_s,
                              _utc(s, "cycle_min_epoch_utc", DEFAULT_CYCLE_MINIMUM_UTC), ap_min, ap_max)


def _constant(s: _Spec) -> ConstantSolarActivity:
    return ConstantSolarActivity(s.number("f107_sfu", "sfu", lo=0.0, lo_open=True, required=True),
                                 s.number("f107a_sfu", "sfu", lo=0.0, lo_open=True, required=True),
                                 s.number("ap", "(Ap index)", lo=0.0, hi=AP_MAX, required=True))


def make_atmosphere(spec: dict, epoch: np.datetime64, source_name: str = DEFAULT_SOURCE_NAME, *,
                    path: str = "drag.atmosphere", base_dir: str | Path | None = None) -> Atmosphere:
    """Build an :class:`~sim.forces.atmosphere.base.Atmosphere` from a plain dict (module docstring).

    Parameters
    ----------
    spec : the atmosphere table of the input.
    epoch : scenario epoch (UTC ``numpy.datetime64``), needed by time-dependent models.
    source_name : name of the input (file name) for error messages.
    path : field path of ``spec`` in the input, for error messages.
    base_dir : folder against which relative solar-activity table paths are resolved.
    """
    s = _Spec(spec, path, source_name)
    model = s.text("model", choices=("exponential", "vallado", "nrlmsis"))
    if model == "exponential":
        s.check_keys(("model", "rho0_kgpm3", "h0_m", "scale_height_m"))
        return _exponential(s)
    if model == "vallado":
        s.check_keys(("model",))
        return ValladoAtmosphere()
    s.check_keys(("model", "solar_activity", "band_inclination_deg", "refresh_s", "ut_samples", "version",
                  "f107_previous_day") + _NRLMSIS_CONSTANT_KEYS)
    inline = [k for k in _NRLMSIS_CONSTANT_KEYS if s.has(k)]
    if s.has("solar_activity"):
        if inline:
            s.fail(inline[0], "give either f107_sfu/f107a_sfu/ap or solar_activity, not both")
        source = make_solar_activity(s.spec["solar_activity"], epoch, source_name,
                                     f"{path}.solar_activity", base_dir)
    elif inline:
        source = _constant(s)
    else:
        s.fail("solar_activity", "missing: nrlmsis needs f107_sfu, f107a_sfu and ap, or a solar_activity table")
    band = None
    if s.has("band_inclination_deg"):
        band = math.radians(s.number("band_inclination_deg", "deg", lo=0.0, hi=180.0))
    refresh = s.number("refresh_s", "s", 10800.0, lo=60.0, hi=86400.0)
    if abs(86400.0 / refresh - round(86400.0 / refresh)) > 1e-9:
        s.fail("refresh_s", f"must divide a day (86400 s), got {refresh:g} s")
    version = s.number("version", "(NRLMSIS version)", 2.1)
    if version not in MSIS_VERSIONS:
        s.fail("version", f"must be one of 2.1, 2.0, 0, got {version:g}")
    return NrlmsisAtmosphere(epoch, source, band_inclination_rad=band, refresh_s=refresh,
                             ut_samples=s.integer("ut_samples", 1, 1), version=version,
                             f107_previous_day=s.boolean("f107_previous_day", True))


def _exponential(s: _Spec) -> ExponentialAtmosphere:
    """The exponential model of a spec, each key within its plausible range, the density checked at ``h0_m``."""
    rho0 = s.number("rho0_kgpm3", "kg/m^3", lo=0.0, lo_open=True, required=True)
    h0 = s.plausible("h0_m", s.number("h0_m", "m", required=True), "atmosphere_h0_m")
    scale = s.number("scale_height_m", "m", lo=0.0, lo_open=True, required=True)
    s.plausible("scale_height_m", scale, "scale_height_m")
    tail = implausible_density(rho0, h0, f"h0_m = {h0:g}")
    if tail is not None:
        s.fail("rho0_kgpm3", tail)
    return ExponentialAtmosphere(rho0_kgpm3=rho0, h0_m=h0, scale_height_m=scale)


class AtmosphereSettings(Protocol):
    """The density-model keys of a validated scenario ``[force_model]`` (SI; the unused ones are None).

    The scenario loader's ``ForceModelSpec`` record is one: its values were checked against
    :data:`sim.io.schema.fields.FORCE_MODEL` at load, and solar-activity table paths resolved.
    """

    atmosphere: str
    rho0_kgpm3: float | None
    h0_m: float | None
    scale_height_m: float | None
    solar_activity: str | None
    f107_sfu: float | None
    f107a_sfu: float | None
    ap: float | None
    solar_activity_file: str | None
    f107_min_sfu: float | None
    f107_max_sfu: float | None
    cycle_min_epoch_utc: str | None
    cycle_period_s: float | None


def atmosphere_from_settings(fm: AtmosphereSettings, epoch: np.datetime64) -> Atmosphere:
    """The atmosphere of a validated scenario ``[force_model]``, built without validating it again.

    The NRLMSIS options beyond the scenario keys take :func:`make_atmosphere`'s defaults (global mean, refresh
    every 10800 s, one UT sample, version 2.1, the previous day's F10.7).
    """
    if fm.atmosphere == "exponential":
        return ExponentialAtmosphere(rho0_kgpm3=fm.rho0_kgpm3, h0_m=fm.h0_m, scale_height_m=fm.scale_height_m)
    if fm.atmosphere == "vallado":
        return ValladoAtmosphere()
    if fm.solar_activity == "constant":
        source = ConstantSolarActivity(fm.f107_sfu, fm.f107a_sfu, fm.ap)
    elif fm.solar_activity == "table":
        source = TableSolarActivity.from_csv(Path(fm.solar_activity_file), epoch, "auto")
    else:
        source = SolarCycleActivity(epoch, fm.f107_min_sfu, fm.f107_max_sfu, fm.cycle_period_s,
                                    parse_epoch_utc(fm.cycle_min_epoch_utc), fm.ap, fm.ap)
    return NrlmsisAtmosphere(epoch, source)
