"""Manoeuvres are data: validated plan tables, and the kernels that execute them.

A policy returns a :class:`Plan`: a table of impulses (``sat_id, t_ns, dv_r_mps, dv_t_mps, dv_n_mps,
kind, policy`` and optionally ``u_rad``, the argument of latitude at which to fire on or after ``t_ns``)
and a table of finite burns (``sat_id, t_ns, duration_s, thrust_n, attitude, dir_1, dir_2, dir_3, kind,
policy``; attitude ``"rtn"`` or ``"inertial"``, direction a unit vector in that frame).

Executing an impulse rotates the RTN vector to inertial with the satellite's current state and
updates the mass by the rocket equation ``m1 = m0 exp(-|dv| / (Isp g0))``. A tank that cannot deliver
the burn refuses it (never negative propellant). Execution errors perturb the magnitude (fraction,
Gaussian) and the pointing (angle, Gaussian, about a random axis normal to the burn).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.core.constants import G0_MPS2
from sim.kernels.frames import rtn_to_eci

IMPULSE_COLUMNS = ("sat_id", "t_ns", "dv_r_mps", "dv_t_mps", "dv_n_mps", "kind", "policy", "u_rad")
BURN_COLUMNS = ("sat_id", "t_ns", "duration_s", "thrust_n", "attitude", "dir_1", "dir_2", "dir_3", "kind",
                "policy")
#: A planned impulse smaller than this is dropped (below any thruster's minimum impulse bit), m/s.
MIN_DV_MPS = 1e-6


def _col(values, dtype):
    return np.asarray(values, dtype=dtype).reshape(-1)


@dataclass(frozen=True)
class ImpulseTable:
    """Impulsive manoeuvres (one row each). ``u_rad`` NaN means 'at t_ns'."""

    sat_id: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    t_ns: np.ndarray = field(default_factory=lambda: np.array([], dtype=np.int64))
    dv_r_mps: np.ndarray = field(default_factory=lambda: np.array([]))
    dv_t_mps: np.ndarray = field(default_factory=lambda: np.array([]))
    dv_n_mps: np.ndarray = field(default_factory=lambda: np.array([]))
    kind: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    policy: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    u_rad: np.ndarray = field(default_factory=lambda: np.array([]))

    def __len__(self) -> int:
        return int(self.t_ns.size)

    @staticmethod
    def from_rows(rows: list[dict]) -> ImpulseTable:
        """Build from dicts with the :data:`IMPULSE_COLUMNS` keys (``u_rad`` optional)."""
        if not rows:
            return ImpulseTable()
        get = lambda k, d=None: [r.get(k, d) for r in rows]  # noqa: E731
        return ImpulseTable(sat_id=_col(get("sat_id"), object), t_ns=_col(get("t_ns"), np.int64),
                            dv_r_mps=_col(get("dv_r_mps", 0.0), float), dv_t_mps=_col(get("dv_t_mps", 0.0), float),
                            dv_n_mps=_col(get("dv_n_mps", 0.0), float), kind=_col(get("kind", "keeping"), object),
                            policy=_col(get("policy", ""), object), u_rad=_col(get("u_rad", np.nan), float))

    def rows(self) -> list[dict]:
        return [{c: getattr(self, c)[k] for c in IMPULSE_COLUMNS} for k in range(len(self))]

    def dv_rtn_mps(self) -> np.ndarray:
        return np.stack([self.dv_r_mps, self.dv_t_mps, self.dv_n_mps], axis=1)


@dataclass(frozen=True)
class BurnTable:
    """Finite burns (one row each): constant thrust ``thrust_n`` for ``duration_s`` from ``t_ns``."""

    sat_id: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    t_ns: np.ndarray = field(default_factory=lambda: np.array([], dtype=np.int64))
    duration_s: np.ndarray = field(default_factory=lambda: np.array([]))
    thrust_n: np.ndarray = field(default_factory=lambda: np.array([]))
    attitude: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    dir_1: np.ndarray = field(default_factory=lambda: np.array([]))
    dir_2: np.ndarray = field(default_factory=lambda: np.array([]))
    dir_3: np.ndarray = field(default_factory=lambda: np.array([]))
    kind: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    policy: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))

    def __len__(self) -> int:
        return int(self.t_ns.size)

    @staticmethod
    def from_rows(rows: list[dict]) -> BurnTable:
        if not rows:
            return BurnTable()
        get = lambda k, d=None: [r.get(k, d) for r in rows]  # noqa: E731
        return BurnTable(sat_id=_col(get("sat_id"), object), t_ns=_col(get("t_ns"), np.int64),
                         duration_s=_col(get("duration_s"), float), thrust_n=_col(get("thrust_n"), float),
                         attitude=_col(get("attitude", "rtn"), object), dir_1=_col(get("dir_1", 0.0), float),
                         dir_2=_col(get("dir_2", 1.0), float), dir_3=_col(get("dir_3", 0.0), float),
                         kind=_col(get("kind", "keeping"), object), policy=_col(get("policy", ""), object))

    def rows(self) -> list[dict]:
        return [{c: getattr(self, c)[k] for c in BURN_COLUMNS} for k in range(len(self))]


@dataclass(frozen=True)
class Plan:
    """What a policy returns: impulses and finite burns (either may be empty), and optionally the times
    at which it wants an extra policy check (an on-demand check, e.g. right after a manoeuvre sequence)."""

    impulses: ImpulseTable = field(default_factory=ImpulseTable)
    burns: BurnTable = field(default_factory=BurnTable)
    recheck_ns: tuple[int, ...] = ()

    def __len__(self) -> int:
        return len(self.impulses) + len(self.burns)


class PlanError(ValueError):
    """A policy returned an invalid plan (names the row and column)."""


def validate_plan(plan: Plan, known_ids: set[str], now_ns: int, policy_name: str,
                  max_dv_mps: float = 1000.0) -> Plan:
    """Check a plan and drop negligible impulses; raise :class:`PlanError` naming the bad row/column."""
    if not isinstance(plan, Plan):
        raise PlanError(f"policy {policy_name!r}: check() must return a Plan, got {type(plan).__name__}")
    imp = plan.impulses
    for name in IMPULSE_COLUMNS:
        if getattr(imp, name).shape != (len(imp),):
            raise PlanError(f"policy {policy_name!r}: impulses.{name}: expected {len(imp)} values")
    for k in range(len(imp)):
        where = f"policy {policy_name!r}: impulses row {k}"
        if imp.sat_id[k] not in known_ids:
            raise PlanError(f"{where}: sat_id: unknown satellite {imp.sat_id[k]!r}")
        if imp.t_ns[k] < now_ns:
            raise PlanError(f"{where}: t_ns: {imp.t_ns[k]} is in the past (now {now_ns})")
        dv = np.array([imp.dv_r_mps[k], imp.dv_t_mps[k], imp.dv_n_mps[k]])
        if not np.all(np.isfinite(dv)) or np.linalg.norm(dv) > max_dv_mps:
            raise PlanError(f"{where}: dv_rtn_mps: must be finite and <= {max_dv_mps:g} m/s, got {dv}")
    keep = np.linalg.norm(imp.dv_rtn_mps(), axis=1) >= MIN_DV_MPS if len(imp) else np.zeros(0, bool)
    imp = ImpulseTable(**{c: getattr(imp, c)[keep] for c in IMPULSE_COLUMNS})
    burns = plan.burns
    for k in range(len(burns)):
        where = f"policy {policy_name!r}: burns row {k}"
        if burns.sat_id[k] not in known_ids:
            raise PlanError(f"{where}: sat_id: unknown satellite {burns.sat_id[k]!r}")
        if burns.t_ns[k] < now_ns:
            raise PlanError(f"{where}: t_ns: {burns.t_ns[k]} is in the past (now {now_ns})")
        if not burns.duration_s[k] > 0 or not burns.thrust_n[k] > 0:
            raise PlanError(f"{where}: duration_s and thrust_n must be > 0 (s, N)")
        if burns.attitude[k] not in ("rtn", "inertial"):
            raise PlanError(f"{where}: attitude: must be 'rtn' or 'inertial', got {burns.attitude[k]!r}")
        d = np.array([burns.dir_1[k], burns.dir_2[k], burns.dir_3[k]])
        if not abs(np.linalg.norm(d) - 1.0) < 1e-6:
            raise PlanError(f"{where}: dir_1..3: must be a unit vector, got {d}")
    for t in plan.recheck_ns:
        if int(t) < now_ns:
            raise PlanError(f"policy {policy_name!r}: recheck_ns: {t} is in the past (now {now_ns})")
    return Plan(impulses=imp, burns=burns, recheck_ns=tuple(int(t) for t in plan.recheck_ns))


def propellant_for_dv_kg(mass_kg, dv_mps, isp_s):
    """Propellant an impulse of ``dv_mps`` burns from a satellite of wet mass ``mass_kg``, kg."""
    return np.asarray(mass_kg) * (1.0 - np.exp(-np.asarray(dv_mps) / (np.asarray(isp_s) * G0_MPS2)))


def perturb_dv(dv_rtn_mps: np.ndarray, magnitude_sigma_frac: float, pointing_sigma_rad: float,
               rng: np.random.Generator, magnitude_bias_frac: float = 0.0,
               pointing_bias_rad: float = 0.0) -> np.ndarray:
    """Execution error model for one impulse ``(3,)``: scale by ``1 + bias + N(0, sigma)`` and tilt the
    direction by ``bias + |N(0, sigma)|`` about a uniformly random axis normal to it."""
    dv = np.asarray(dv_rtn_mps, dtype=float)
    mag = np.linalg.norm(dv)
    if mag == 0.0:
        return dv.copy()
    scale = 1.0 + magnitude_bias_frac + (rng.normal(0.0, magnitude_sigma_frac) if magnitude_sigma_frac > 0 else 0.0)
    tilt = pointing_bias_rad + (abs(rng.normal(0.0, pointing_sigma_rad)) if pointing_sigma_rad > 0 else 0.0)
    u = dv / mag
    if tilt != 0.0:
        helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        p = np.cross(u, helper)
        p /= np.linalg.norm(p)
        q = np.cross(u, p)
        phi = rng.uniform(0.0, 2.0 * np.pi)
        axis = np.cos(phi) * p + np.sin(phi) * q
        u = np.cos(tilt) * u + np.sin(tilt) * np.cross(axis, u)
    return mag * max(scale, 0.0) * u


def apply_impulse(state_eci: np.ndarray, dv_rtn_mps: np.ndarray) -> np.ndarray:
    """New inertial state(s) after an impulse given in the RTN frame of the current state(s)."""
    s = np.array(state_eci, dtype=float, copy=True)
    s[..., 3:6] += rtn_to_eci(dv_rtn_mps, s)
    return s
