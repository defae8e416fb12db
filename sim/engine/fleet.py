"""The fleet: every satellite of a run as arrays (satellites first), and the read-only view policies get.

The engine owns a :class:`Fleet` and is the only code that changes it. Policies receive a
:class:`FleetView`: a frozen snapshot whose arrays are read-only, with the state as the policy's
navigation sees it (optionally noisy), osculating and mean elements, masses and status.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.core.constants import EarthModel

ACTIVE = 0
REENTERED = 1
FAILED = 2
STATUS_NAMES = {ACTIVE: "active", REENTERED: "reentered", FAILED: "failed"}


@dataclass
class Fleet:
    """Mutable per-satellite arrays (shape (n,) unless noted), SI units.

    ``nominal_mean`` (n, 6) holds each satellite's nominal slot as mean nonsingular elements
    ``(a, ex, ey, i, raan, alpha)`` at the epoch (alpha = mean argument of latitude); ``group`` the plane
    (or formation) label and ``slot`` the index inside it. ``cr_area_m2`` is the radiation-pressure
    coefficient times the sunlit area, m^2 (zeros when absent; used only when the force model has SRP).
    ``retired_ns`` is when a satellite left the run (reentry, numerical failure), ``exhausted_ns`` when it ran
    out of propellant (its tank empty, or too low for a planned burn: :mod:`sim.engine.burns`), ns since the
    epoch; -1 not (yet).
    """

    ids: tuple[str, ...]
    state_eci: np.ndarray
    mass_kg: np.ndarray
    dry_mass_kg: np.ndarray
    cd_area_m2: np.ndarray
    isp_s: np.ndarray
    thrust_n: np.ndarray
    group: np.ndarray
    slot: np.ndarray
    nominal_mean: np.ndarray
    cr_area_m2: np.ndarray = None
    status: np.ndarray = None
    dv_cum_mps: np.ndarray = None
    drag_dv_mps: np.ndarray = None
    n_manoeuvres: np.ndarray = None
    retired_ns: np.ndarray = None
    exhausted_ns: np.ndarray = None

    def __post_init__(self) -> None:
        n = len(self.ids)
        if len(set(self.ids)) != n:
            raise ValueError("ids: satellite ids must be unique")
        for name in ("mass_kg", "dry_mass_kg", "cd_area_m2", "isp_s", "thrust_n", "group", "slot"):
            arr = getattr(self, name)
            if np.shape(arr) != (n,):
                raise ValueError(f"{name}: expected shape ({n},), got {np.shape(arr)}")
        if np.shape(self.state_eci) != (n, 6) or np.shape(self.nominal_mean) != (n, 6):
            raise ValueError("state_eci, nominal_mean: expected shape (n, 6)")
        if np.any(self.dry_mass_kg > self.mass_kg) or np.any(self.dry_mass_kg <= 0):
            raise ValueError("dry_mass_kg: must be > 0 kg and <= mass_kg")
        self.state_eci = np.array(self.state_eci, dtype=float)
        self.mass_kg = np.array(self.mass_kg, dtype=float)
        self.cr_area_m2 = np.zeros(n) if self.cr_area_m2 is None else np.array(self.cr_area_m2, dtype=float)
        if self.cr_area_m2.shape != (n,):
            raise ValueError(f"cr_area_m2: expected shape ({n},), got {self.cr_area_m2.shape}")
        if self.status is None:
            self.status = np.full(n, ACTIVE, dtype=np.int8)
        for name in ("dv_cum_mps", "drag_dv_mps"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(n))
        if self.n_manoeuvres is None:
            self.n_manoeuvres = np.zeros(n, dtype=np.int64)
        for name in ("retired_ns", "exhausted_ns"):
            if getattr(self, name) is None:
                setattr(self, name, np.full(n, -1, dtype=np.int64))
        self.index = {sid: k for k, sid in enumerate(self.ids)}

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def propellant_kg(self) -> np.ndarray:
        return self.mass_kg - self.dry_mass_kg

    @property
    def usable_propellant_kg(self) -> np.ndarray:
        """Propellant a policy may plan with, kg: none once the satellite has run dry (``exhausted_ns``), even
        if a residual is left that a planned burn needed more than."""
        return np.where(self.exhausted_ns >= 0, 0.0, self.propellant_kg)

    @property
    def active(self) -> np.ndarray:
        return self.status == ACTIVE

    #: Arrays that change during a run (checkpointed).
    DYNAMIC = ("state_eci", "mass_kg", "status", "dv_cum_mps", "drag_dv_mps", "n_manoeuvres", "retired_ns",
               "exhausted_ns")


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class FleetView:
    """What a policy sees at a check (all arrays read-only copies; shapes (n,) or (n, 6)).

    Attributes
    ----------
    t_ns : time since the scenario epoch, ns; ``t_s`` the same in seconds.
    epoch : scenario epoch (UTC ``datetime64``).
    earth : Earth constants of the run.
    ids, group, slot, status : identity and state of each satellite (``status`` codes of this module).
    state_eci : inertial states as navigation gives them (m, m/s).
    osc_nonsingular : osculating nonsingular elements ``(a, ex, ey, i, raan, u)`` (true argument of latitude).
    mean_nonsingular : mean nonsingular elements ``(a, ex, ey, i, raan, alpha)`` (mean argument of latitude).
    mass_kg, propellant_kg, isp_s, thrust_n, cd_area_m2 : spacecraft; ``propellant_kg`` is what may still be
        planned with (:attr:`Fleet.usable_propellant_kg`: 0 once a satellite has run dry).
    nominal_mean : each satellite's nominal slot at the epoch (mean elements).
    """

    t_ns: int
    epoch: np.datetime64
    earth: EarthModel
    ids: tuple[str, ...]
    group: np.ndarray
    slot: np.ndarray
    status: np.ndarray
    state_eci: np.ndarray
    osc_nonsingular: np.ndarray
    mean_nonsingular: np.ndarray
    mass_kg: np.ndarray
    propellant_kg: np.ndarray
    isp_s: np.ndarray
    thrust_n: np.ndarray
    cd_area_m2: np.ndarray
    nominal_mean: np.ndarray
    extras: dict = field(default_factory=dict)

    @property
    def t_s(self) -> float:
        return self.t_ns / 1e9

    @property
    def active(self) -> np.ndarray:
        return self.status == ACTIVE

    def index(self, sat_id: str) -> int:
        return self.ids.index(sat_id)


def make_view(fleet: Fleet, t_ns: int, epoch, earth: EarthModel, state_eci: np.ndarray, osc_nonsingular: np.ndarray,
              mean_nonsingular: np.ndarray, extras: dict | None = None) -> FleetView:
    """Freeze a snapshot of ``fleet`` for a policy (the state passed may carry navigation noise)."""
    return FleetView(t_ns=int(t_ns), epoch=epoch, earth=earth, ids=fleet.ids, group=_ro(fleet.group),
                     slot=_ro(fleet.slot), status=_ro(fleet.status), state_eci=_ro(state_eci),
                     osc_nonsingular=_ro(osc_nonsingular),
                     mean_nonsingular=_ro(mean_nonsingular),
                     mass_kg=_ro(fleet.mass_kg), propellant_kg=_ro(fleet.usable_propellant_kg),
                     isp_s=_ro(fleet.isp_s), thrust_n=_ro(fleet.thrust_n), cd_area_m2=_ro(fleet.cd_area_m2),
                     nominal_mean=_ro(fleet.nominal_mean), extras=dict(extras or {}))
