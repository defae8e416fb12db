"""Solar and geomagnetic activity inputs for the atmosphere: F10.7, its 81-day mean F10.7A, and Ap.

Every source answers two questions about time ``t_s`` (seconds since the scenario epoch, UTC):

* ``at(t_s) -> (f107_sfu, f107a_sfu, ap)``: the daily 10.7 cm solar radio flux of the UTC day
  containing ``t_s`` (solar flux units, 1 sfu = 1e-22 W m^-2 Hz^-1, observed at the Earth's
  distance), the 81-day mean of F10.7 centred on that day (sfu), and the daily planetary
  geomagnetic index Ap of that day. Vectorised: the three arrays have the shape of ``t_s``.
* ``change_times_s(t0_s, t1_s)``: the times in ``(t0_s, t1_s]`` at which the values may change
  (UTC midnights for daily sources, none for a constant source), so the engine can refresh
  atmosphere fits there.

Three sources:

* :class:`ConstantSolarActivity`: fixed values.
* :class:`TableSolarActivity`: one row per UTC day, read from a CSV file by
  :meth:`TableSolarActivity.from_csv`. Two layouts are accepted (detected from the header):

  - keepsim: columns ``date,f107_sfu,f107a_sfu,ap`` (any order, extra columns ignored),
    ``date`` as ``YYYY-MM-DD``; ``#`` starts a comment line.
  - CelesTrak ``SW-All.csv`` (T.S. Kelso, CelesTrak "Space Weather Data" format): columns
    ``DATE``, ``F10.7_OBS``, ``F10.7_OBS_CENTER81``, ``AP_AVG`` are used. Monthly-predicted rows
    (``F10.7_DATA_TYPE`` = ``PRM``) and rows whose required fields are blank (CelesTrak leaves Ap
    blank beyond its daily predictions) are skipped; a request for a skipped day is an error.
* :class:`SolarCycleActivity`: a smooth 11-year cycle
  ``F10.7 = Fmin + (Fmax - Fmin) sin^2(pi (t - t_min) / P)`` sampled once per UTC day (at noon),
  with F10.7A the exact 81-day centred mean of those daily values and Ap following the same
  shape between ``ap_min`` and ``ap_max`` (equal, hence constant, by default).

NRLMSIS convention (Emmert et al., 2021, NRLMSIS 2.0, *Earth and Space Science* 8; the pymsis
documentation): the model wants the F10.7 of the *previous* day, F10.7A centred on the current day
and the daily Ap of the current day. Sources return same-day values; the NRLMSIS wrapper applies
the one-day lag itself.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from sim.core.constants import DAY_S, JULIAN_YEAR_S
from sim.core.time import parse_epoch_utc

#: Ap is defined on 0..400 (Bartels' 3-hourly ap scale); daily Ap is a mean of those.
AP_MAX = 400.0
#: Days in the centred F10.7 mean (F10.7A): 40 days either side of the day.
F107A_WINDOW_DAYS = 81
#: Default cycle: a minimum of F10.7 in December 2019 (the cycle 24/25 minimum announced by the
#: NASA/NOAA Solar Cycle 25 Prediction Panel, 2020) and an 11-year period.
DEFAULT_CYCLE_MINIMUM_UTC = "2019-12-01T00:00:00Z"
DEFAULT_CYCLE_PERIOD_S = 11.0 * JULIAN_YEAR_S
#: Shortest accepted period: two F10.7A windows.
MIN_CYCLE_PERIOD_S = 2.0 * 81 * DAY_S
#: Smoothed-cycle F10.7 range typical of solar cycles 23-25, sfu.
DEFAULT_F107_MIN_SFU = 70.0
DEFAULT_F107_MAX_SFU = 180.0
DEFAULT_AP = 15.0


@runtime_checkable
class SolarActivitySource(Protocol):
    """What the atmosphere needs of a solar-activity source (see the module docstring)."""

    def at(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(f107_sfu, f107a_sfu, ap)`` at ``t_s`` (seconds since the epoch), shaped like ``t_s``."""
        ...

    def change_times_s(self, t0_s: float, t1_s: float) -> np.ndarray:
        """Times in ``(t0_s, t1_s]`` (s since the epoch) at which the values may change, sorted."""
        ...


# --------------------------------------------------------------------------------------------------
# UTC day arithmetic (kernels).
# --------------------------------------------------------------------------------------------------
def _epoch_day_and_offset(epoch: np.datetime64) -> tuple[int, float]:
    """UTC day number of the epoch (days since 1970-01-01) and seconds from that midnight."""
    ep = np.datetime64(epoch, "ns")
    day = ep.astype("datetime64[D]")
    offset_s = float((ep - day.astype("datetime64[ns]")) / np.timedelta64(1, "ns")) / 1e9
    return int(day.astype(np.int64)), offset_s


def utc_day_number(epoch: np.datetime64, t_s) -> np.ndarray:
    """UTC day number (days since 1970-01-01, int64) of the instants ``epoch + t_s``; shape of ``t_s``."""
    day0, offset_s = _epoch_day_and_offset(epoch)
    return day0 + np.floor((offset_s + np.asarray(t_s, dtype=float)) / DAY_S).astype(np.int64)


def utc_day_start_s(epoch: np.datetime64, day_number) -> np.ndarray:
    """Seconds since ``epoch`` of 00:00 UTC of the given day numbers (inverse of :func:`utc_day_number`)."""
    day0, offset_s = _epoch_day_and_offset(epoch)
    return (np.asarray(day_number, dtype=np.int64) - day0) * DAY_S - offset_s


def utc_midnights_s(epoch: np.datetime64, t0_s: float, t1_s: float) -> np.ndarray:
    """UTC midnights in ``(t0_s, t1_s]`` as seconds since ``epoch``, shape (k,)."""
    if not t1_s > t0_s:
        return np.empty(0)
    first = int(utc_day_number(epoch, t0_s)) + 1
    last = int(utc_day_number(epoch, t1_s))
    return utc_day_start_s(epoch, np.arange(first, last + 1))


def _day_label(day_number) -> str:
    return str(np.datetime64(int(day_number), "D"))


# --------------------------------------------------------------------------------------------------
# Validation shared by the sources.
# --------------------------------------------------------------------------------------------------
def _check_flux(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name}: must be a finite number > 0 sfu, got {value!r}")
    return v


def _check_ap(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v <= AP_MAX):
        raise ValueError(f"{name}: must be in [0, {AP_MAX:g}] (Ap index), got {value!r}")
    return v


# --------------------------------------------------------------------------------------------------
# Constant.
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ConstantSolarActivity:
    """Fixed F10.7 (sfu), F10.7A (sfu) and Ap; never changes.

    Example
    -------
    >>> ConstantSolarActivity(150.0, 150.0, 15.0).at([0.0, 1e6])[0]
    array([150., 150.])
    """

    f107_sfu: float
    f107a_sfu: float
    ap: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "f107_sfu", _check_flux("f107_sfu", self.f107_sfu))
        object.__setattr__(self, "f107a_sfu", _check_flux("f107a_sfu", self.f107a_sfu))
        object.__setattr__(self, "ap", _check_ap("ap", self.ap))

    def at(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        shape = np.shape(t_s)
        return (np.full(shape, self.f107_sfu), np.full(shape, self.f107a_sfu), np.full(shape, self.ap))

    def change_times_s(self, t0_s: float, t1_s: float) -> np.ndarray:
        return np.empty(0)


# --------------------------------------------------------------------------------------------------
# Table.
# --------------------------------------------------------------------------------------------------
_KEEPSIM_COLUMNS = ("date", "f107_sfu", "f107a_sfu", "ap")
_CELESTRAK_COLUMNS = ("DATE", "F10.7_OBS", "F10.7_OBS_CENTER81", "AP_AVG")


@dataclass(frozen=True, eq=False)
class TableSolarActivity:
    """Daily values from a table, one row per UTC day (strictly increasing dates; gaps allowed).

    Attributes
    ----------
    epoch : scenario epoch (UTC ``datetime64``); ``t_s`` counts from it.
    day_number : (m,) int64 UTC day numbers (days since 1970-01-01) of the rows.
    f107_sfu, f107a_sfu, ap : (m,) daily F10.7 (sfu), centred 81-day F10.7A (sfu), daily Ap.
    source : where the table came from, for error messages.
    """

    epoch: np.datetime64
    day_number: np.ndarray
    f107_sfu: np.ndarray
    f107a_sfu: np.ndarray
    ap: np.ndarray
    source: str = "<table>"

    def __post_init__(self) -> None:
        days = np.asarray(self.day_number, dtype=np.int64)
        cols = [np.asarray(c, dtype=float) for c in (self.f107_sfu, self.f107a_sfu, self.ap)]
        if days.ndim != 1 or days.size == 0 or any(c.shape != days.shape for c in cols):
            raise ValueError(f"{self.source}: the table needs one or more rows and equal-length columns")
        if np.any(np.diff(days) <= 0):
            k = int(np.argmax(np.diff(days) <= 0)) + 1
            raise ValueError(f"{self.source}: dates must increase strictly, row {k} "
                             f"({_day_label(days[k])}) follows {_day_label(days[k - 1])}")
        for name, c, ok in (("f107_sfu", cols[0], cols[0] > 0), ("f107a_sfu", cols[1], cols[1] > 0),
                            ("ap", cols[2], (cols[2] >= 0) & (cols[2] <= AP_MAX))):
            bad = ~(np.isfinite(c) & ok)
            if np.any(bad):
                k = int(np.argmax(bad))
                unit = "Ap index in [0, 400]" if name == "ap" else "sfu > 0"
                raise ValueError(f"{self.source}: {name} on {_day_label(days[k])}: expected {unit}, "
                                 f"got {c[k]!r}")
        object.__setattr__(self, "epoch", np.datetime64(self.epoch, "ns"))
        object.__setattr__(self, "day_number", days)
        object.__setattr__(self, "f107_sfu", cols[0])
        object.__setattr__(self, "f107a_sfu", cols[1])
        object.__setattr__(self, "ap", cols[2])

    @classmethod
    def from_csv(cls, path, epoch: np.datetime64, layout: str = "auto") -> TableSolarActivity:
        """Read a keepsim or CelesTrak ``SW-All.csv`` table.

        ``layout`` is ``auto`` (from the header), ``keepsim`` or ``celestrak``. Errors name the file,
        the line and the column of a bad value.
        """
        days, cols = read_solar_activity_csv(path, layout)
        return cls(epoch, days, cols[0], cols[1], cols[2], source=str(path))

    @property
    def first_day(self) -> str:
        return _day_label(self.day_number[0])

    @property
    def last_day(self) -> str:
        return _day_label(self.day_number[-1])

    def _rows(self, t_s) -> np.ndarray:
        days = utc_day_number(self.epoch, t_s)
        idx = np.searchsorted(self.day_number, days)
        idx_c = np.clip(idx, 0, self.day_number.size - 1)
        missing = self.day_number[idx_c] != days
        if np.any(missing):
            bad = np.atleast_1d(days[missing] if days.ndim else days)[0]
            if bad < self.day_number[0] or bad > self.day_number[-1]:
                raise ValueError(f"{self.source}: date {_day_label(bad)} (t = "
                                 f"{float(utc_day_start_s(self.epoch, bad)):.0f} s from the epoch) is "
                                 f"outside the table range {self.first_day} .. {self.last_day}")
            raise ValueError(f"{self.source}: no row for date {_day_label(bad)} (the table has a gap "
                             f"there)")
        return idx_c

    def at(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        i = self._rows(t_s)
        return self.f107_sfu[i], self.f107a_sfu[i], self.ap[i]

    def change_times_s(self, t0_s: float, t1_s: float) -> np.ndarray:
        return utc_midnights_s(self.epoch, t0_s, t1_s)


def read_solar_activity_csv(path, layout: str = "auto") -> tuple[np.ndarray, list[np.ndarray]]:
    """Parse a solar-activity CSV file into ``(day_number (m,), [f107_sfu, f107a_sfu, ap])``.

    See the module docstring for the two layouts. Raises ``ValueError`` naming the file, line and
    column of the first bad value, or the missing columns.
    """
    if layout not in ("auto", "keepsim", "celestrak"):
        raise ValueError(f"layout: must be 'auto', 'keepsim' or 'celestrak', got {layout!r}")
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ValueError(f"{p}: cannot read the solar-activity file ({exc.strerror})") from None
    lines = [(n, s) for n, s in enumerate(text.splitlines(), start=1)
             if s.strip() and not s.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{p}: no header line found (expected columns {','.join(_KEEPSIM_COLUMNS)})")
    header_line, header_text = lines[0]
    header = [h.strip() for h in next(csv.reader([header_text]))]
    if layout == "auto":
        layout = "celestrak" if all(c in header for c in _CELESTRAK_COLUMNS) else "keepsim"
    wanted = _CELESTRAK_COLUMNS if layout == "celestrak" else _KEEPSIM_COLUMNS
    missing = [c for c in wanted if c not in header]
    if missing:
        raise ValueError(f"{p}:{header_line}: header lacks column(s) {', '.join(missing)} "
                         f"(the {layout} layout needs {','.join(wanted)})")
    col = [header.index(c) for c in wanted]
    type_col = header.index("F10.7_DATA_TYPE") if "F10.7_DATA_TYPE" in header else None
    units = ("", "sfu > 0", "sfu > 0", "Ap index in [0, 400]")
    days: list[int] = []
    values: list[list[float]] = [[], [], []]
    for line_no, row_text in lines[1:]:
        row = [c.strip() for c in next(csv.reader([row_text]))]
        if len(row) < len(header):
            row += [""] * (len(header) - len(row))
        if layout == "celestrak":
            if type_col is not None and row[type_col] == "PRM":
                continue
            if any(row[j] == "" for j in col):
                continue
        try:
            day = int(np.datetime64(row[col[0]], "D").astype(np.int64))
            if len(row[col[0]]) != 10:
                raise ValueError
        except ValueError:
            raise ValueError(f"{p}:{line_no}: column {wanted[0]}: expected a date YYYY-MM-DD, "
                             f"got {row[col[0]]!r}") from None
        parsed = []
        for k in (1, 2, 3):
            txt = row[col[k]]
            try:
                v = float(txt)
            except ValueError:
                v = math.nan
            ok = math.isfinite(v) and (0.0 <= v <= AP_MAX if k == 3 else v > 0.0)
            if not ok:
                raise ValueError(f"{p}:{line_no}: column {wanted[k]}: expected a number, {units[k]}, "
                                 f"got {txt!r}")
            parsed.append(v)
        if days and day <= days[-1]:
            raise ValueError(f"{p}:{line_no}: column {wanted[0]}: dates must increase strictly, "
                             f"{row[col[0]]} follows {_day_label(days[-1])}")
        days.append(day)
        for k in range(3):
            values[k].append(parsed[k])
    if not days:
        raise ValueError(f"{p}: no data rows after the header")
    return np.asarray(days, dtype=np.int64), [np.asarray(v) for v in values]


# --------------------------------------------------------------------------------------------------
# Solar-cycle model.
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SolarCycleActivity:
    """Smooth solar cycle, sampled once per UTC day at 12:00 UTC.

    ``F(t) = Fmin + (Fmax - Fmin) s(t)``, ``s(t) = sin^2(pi (t - t_min) / P) = (1 - cos w tau)/2``
    with ``w = 2 pi / P`` and ``tau = t - t_min``. The daily value of day d is ``F(noon of d)``;
    F10.7A of day d is the mean of the 81 daily values d-40 .. d+40, in closed form (a Dirichlet
    kernel): ``mean_k cos(w (tau_d + k D)) = cos(w tau_d) sin(81 w D / 2) / (81 sin(w D / 2))``,
    D = 1 day. Ap = ``ap_min + (ap_max - ap_min) s`` on the same daily samples.

    Attributes
    ----------
    epoch : scenario epoch (UTC ``datetime64``).
    f107_min_sfu, f107_max_sfu : cycle minimum and maximum of F10.7, sfu (0 < min <= max).
    period_s : cycle period P, s (default 11 Julian years).
    minimum_epoch : UTC instant of a cycle minimum (default 2019-12-01).
    ap_min, ap_max : Ap at the cycle minimum and maximum (default 15 and 15: constant).

    Example
    -------
    >>> src = SolarCycleActivity(np.datetime64("2025-06-01"))
    >>> float(src.at(0.0)[0]) > 160.0  # near the default cycle maximum
    True
    """

    epoch: np.datetime64
    f107_min_sfu: float = DEFAULT_F107_MIN_SFU
    f107_max_sfu: float = DEFAULT_F107_MAX_SFU
    period_s: float = DEFAULT_CYCLE_PERIOD_S
    minimum_epoch: np.datetime64 = parse_epoch_utc(DEFAULT_CYCLE_MINIMUM_UTC)
    ap_min: float = DEFAULT_AP
    ap_max: float = DEFAULT_AP

    def __post_init__(self) -> None:
        fmin = _check_flux("f107_min_sfu", self.f107_min_sfu)
        fmax = _check_flux("f107_max_sfu", self.f107_max_sfu)
        if fmax < fmin:
            raise ValueError(f"f107_max_sfu: must be >= f107_min_sfu = {fmin:g} sfu, got {fmax:g}")
        period = float(self.period_s)
        if not (math.isfinite(period) and period >= MIN_CYCLE_PERIOD_S):
            raise ValueError(f"period_s: must be >= {MIN_CYCLE_PERIOD_S:.0f} s (162 days), got {self.period_s!r}")
        object.__setattr__(self, "ap_min", _check_ap("ap_min", self.ap_min))
        object.__setattr__(self, "ap_max", _check_ap("ap_max", self.ap_max))
        object.__setattr__(self, "f107_min_sfu", fmin)
        object.__setattr__(self, "f107_max_sfu", fmax)
        object.__setattr__(self, "period_s", period)
        object.__setattr__(self, "epoch", np.datetime64(self.epoch, "ns"))
        object.__setattr__(self, "minimum_epoch", np.datetime64(self.minimum_epoch, "ns"))

    def _tau_noon_s(self, t_s) -> np.ndarray:
        """Time since the cycle minimum of 12:00 UTC of the day containing ``t_s``, s."""
        noon = utc_day_start_s(self.epoch, utc_day_number(self.epoch, t_s)) + 0.5 * DAY_S
        shift_s = float((self.epoch - self.minimum_epoch) / np.timedelta64(1, "ns")) / 1e9
        return noon + shift_s

    def shape(self, t_s) -> np.ndarray:
        """Daily cycle shape ``s = sin^2(pi tau / P)`` in [0, 1], shape of ``t_s``."""
        w = 2.0 * np.pi / self.period_s
        return 0.5 * (1.0 - np.cos(w * self._tau_noon_s(t_s)))

    def at(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = 2.0 * np.pi / self.period_s
        cos_wt = np.cos(w * self._tau_noon_s(t_s))
        half = 0.5 * w * DAY_S
        kernel = np.sin(F107A_WINDOW_DAYS * half) / (F107A_WINDOW_DAYS * np.sin(half))
        amp = self.f107_max_sfu - self.f107_min_sfu
        s = 0.5 * (1.0 - cos_wt)
        f107 = self.f107_min_sfu + amp * s
        f107a = self.f107_min_sfu + amp * 0.5 * (1.0 - kernel * cos_wt)
        ap = self.ap_min + (self.ap_max - self.ap_min) * s
        return f107, f107a, ap

    def change_times_s(self, t0_s: float, t1_s: float) -> np.ndarray:
        return utc_midnights_s(self.epoch, t0_s, t1_s)


def next_change_s(source: SolarActivitySource, t_s: float, horizon_s: float = 2.0 * DAY_S) -> float:
    """First change time of ``source`` after ``t_s`` within ``horizon_s`` (``inf`` if none)."""
    times = source.change_times_s(t_s, t_s + horizon_s)
    return float(times[0]) if len(times) else math.inf
