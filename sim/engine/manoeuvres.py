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
from typing import ClassVar

import numpy as np

from sim.core.constants import G0_MPS2
from sim.core.errors import PlanError
from sim.kernels.frames import rtn_to_eci

#: A planned impulse smaller than this is dropped (below any thruster's minimum impulse bit), m/s.
MIN_DV_MPS = 1e-6


def _col(values, dtype):
    return np.asarray(values, dtype=dtype).reshape(-1)


class _Table:
    """A manoeuvre table: one array per column of ``SCHEMA`` (``column: (dtype, default)``; default None: a
    row must give it), one row per manoeuvre."""

    SCHEMA: ClassVar[dict[str, tuple]] = {}

    def __len__(self) -> int:
        return int(self.t_ns.size)

    @classmethod
    def from_rows(cls, rows: list[dict]):
        """Build from dicts with the ``SCHEMA`` keys (those with a default optional)."""
        if not rows:
            return cls()
        return cls(**{c: _col([r.get(c, default) for r in rows], dtype) for c, (dtype, default) in cls.SCHEMA.items()})

    def rows(self) -> list[dict]:
        return [{c: getattr(self, c)[k] for c in self.SCHEMA} for k in range(len(self))]


@dataclass(frozen=True)
class ImpulseTable(_Table):
    """Impulsive manoeuvres (one row each). ``u_rad`` NaN means 'at t_ns'."""

    SCHEMA: ClassVar[dict[str, tuple]] = {
        "sat_id": (object, None), "t_ns": (np.int64, None), "dv_r_mps": (float, 0.0), "dv_t_mps": (float, 0.0),
        "dv_n_mps": (float, 0.0), "kind": (object, "keeping"), "policy": (object, ""), "u_rad": (float, np.nan)}

    sat_id: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    t_ns: np.ndarray = field(default_factory=lambda: np.array([], dtype=np.int64))
    dv_r_mps: np.ndarray = field(default_factory=lambda: np.array([]))
    dv_t_mps: np.ndarray = field(default_factory=lambda: np.array([]))
    dv_n_mps: np.ndarray = field(default_factory=lambda: np.array([]))
    kind: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    policy: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    u_rad: np.ndarray = field(default_factory=lambda: np.array([]))

    def dv_rtn_mps(self) -> np.ndarray:
        return np.stack([self.dv_r_mps, self.dv_t_mps, self.dv_n_mps], axis=1)


@dataclass(frozen=True)
class BurnTable(_Table):
    """Finite burns (one row each): constant thrust ``thrust_n`` for ``duration_s`` from ``t_ns``."""

    SCHEMA: ClassVar[dict[str, tuple]] = {
        "sat_id": (object, None), "t_ns": (np.int64, None), "duration_s": (float, None), "thrust_n": (float, None),
        "attitude": (object, "rtn"), "dir_1": (float, 0.0), "dir_2": (float, 1.0), "dir_3": (float, 0.0),
        "kind": (object, "keeping"), "policy": (object, "")}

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


IMPULSE_COLUMNS = tuple(ImpulseTable.SCHEMA)
@dataclass(frozen=True)
class Plan:
    """What a policy returns: impulses and finite burns (either may be empty), and optionally the times
    at which it wants an extra policy check (an on-demand check, e.g. right after a manoeuvre sequence)."""

    impulses: ImpulseTable = field(default_factory=ImpulseTable)
    burns: BurnTable = field(default_factory=BurnTable)
    recheck_ns: tuple[int, ...] = ()

    def __len__(self) -> int:
        return len(self.impulses) + len(self.burns)


def _check_row(table, k: int, what: str, policy_name: str, known_ids, now_ns: int) -> str:
    """Refuse row ``k`` of a plan's ``what`` table if its satellite is unknown or its time is past; its place."""
    where = f"policy {policy_name!r}: {what} row {k}"
    if table.sat_id[k] not in known_ids:
        raise PlanError(f"{where}: sat_id: unknown satellite {table.sat_id[k]!r}")
    if table.t_ns[k] < now_ns:
        raise PlanError(f"{where}: t_ns: {table.t_ns[k]} is in the past (now {now_ns})")
    return where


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
        where = _check_row(imp, k, "impulses", policy_name, known_ids, now_ns)
        dv = np.array([imp.dv_r_mps[k], imp.dv_t_mps[k], imp.dv_n_mps[k]])
        if not np.all(np.isfinite(dv)) or np.linalg.norm(dv) > max_dv_mps:
            raise PlanError(f"{where}: dv_rtn_mps: must be finite and <= {max_dv_mps:g} m/s, got {dv}")
    keep = np.linalg.norm(imp.dv_rtn_mps(), axis=1) >= MIN_DV_MPS if len(imp) else np.zeros(0, bool)
    imp = ImpulseTable(**{c: getattr(imp, c)[keep] for c in IMPULSE_COLUMNS})
    burns = plan.burns
    for k in range(len(burns)):
        where = _check_row(burns, k, "burns", policy_name, known_ids, now_ns)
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
