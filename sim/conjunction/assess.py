"""Assessment of screened conjunctions: covariances, probability of collision, table rows, CDMs, formations.

Covariances come from the scenario, not from orbit determination: every object has 1-sigma RTN position
uncertainties ``sigma0`` growing linearly with the prediction time ``dt`` (time from the screening to the
TCA), ``sigma(dt) = sigma0 + sigma_dot dt`` per axis, uncorrelated in its own RTN frame. The two
covariances are rotated to the inertial frame (:func:`sim.conjunction.pc.cov_rtn_to_eci`), summed and projected on the
encounter plane; Pc is Foster's 2-D integral (:func:`sim.conjunction.pc.probability_of_collision`).

Pairs of a formation are not assessed with covariances: their risk is the minimum separation of the
relative orbit in the radial-normal plane (D'Amico & Montenbruck 2006; :func:`sim.kernels.roe.min_rn_separation_m`)
from the mean relative orbital elements.
"""

from __future__ import annotations

import numpy as np

from sim.conjunction.pc import PcStatus, cov_rtn_to_eci, probability_of_collision
from sim.conjunction.screen import Encounters
from sim.io.ccsds import Cdm, CdmObject
from sim.kernels.frames import rtn_basis
from sim.kernels.roe import min_rn_separation_m, roe_from_mean
from sim.kernels.rotations import eme2000_to_teme_matrix


def rtn_covariance_m2(sigma_rtn_m, sigma_growth_rtn_mps, dt_s) -> np.ndarray:
    """Diagonal RTN position covariances ``diag((sigma0 + sigma_dot dt)^2)``, m^2: ``(n, 3, 3)``.

    ``sigma_rtn_m`` and ``sigma_growth_rtn_mps`` are ``(3,)`` or ``(n, 3)``; ``dt_s`` (n,) prediction times
    (negative values count as 0).
    """
    dt = np.maximum(np.atleast_1d(np.asarray(dt_s, dtype=float)), 0.0)
    sig = np.asarray(sigma_rtn_m, dtype=float) + np.asarray(sigma_growth_rtn_mps, dtype=float) * dt[:, None]
    sig = np.broadcast_to(sig, (dt.size, 3))
    out = np.zeros((dt.size, 3, 3))
    idx = np.arange(3)
    out[:, idx, idx] = sig**2
    return out


def encounter_pc(enc: Encounters, cov1_rtn_m2: np.ndarray, cov2_rtn_m2: np.ndarray, hbr_m: float):
    """Foster Pc of every encounter: ``(pc (n,), status (n,) PcStatus flags)``.

    ``cov1_rtn_m2``/``cov2_rtn_m2`` (n, 3, 3) are each object's position covariance in its own RTN frame.
    """
    n = len(enc)
    if n == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    c1 = cov_rtn_to_eci(cov1_rtn_m2, enc.r1, enc.v1)
    c2 = cov_rtn_to_eci(cov2_rtn_m2, enc.r2, enc.v2)
    res = probability_of_collision(enc.r1, enc.v1, c1, enc.r2, enc.v2, c2, hbr_m, method="foster")
    pc = np.atleast_1d(np.asarray(res.estimate.pc, dtype=float))
    status = np.atleast_1d(np.asarray(res.estimate.status, dtype=np.int64))
    return pc, status


def needs_action(pc, miss_m, pc_threshold: float, miss_limit_m: float | None) -> np.ndarray:
    """Encounters above threshold: ``pc > pc_threshold`` or ``miss < miss_limit_m`` (when given)."""
    out = np.asarray(pc, dtype=float) > pc_threshold
    if miss_limit_m is not None:
        out |= np.asarray(miss_m, dtype=float) < miss_limit_m
    return out


def conjunction_rows(enc: Encounters, names: list[str], pc: np.ndarray, pc_status: np.ndarray,
                     t_screen_ns: int, t0_s: float, kinds: list[str] | None = None) -> list[dict]:
    """Rows of the ``conjunctions`` table (unit-suffixed columns; times in ns since the scenario epoch).

    ``names`` maps the encounter indices to object ids; ``t0_s`` is the scenario time of the grid's 0.
    """
    rows = []
    for k in range(len(enc)):
        st = PcStatus(int(pc_status[k]))
        rows.append({
            "screened_t_ns": int(t_screen_ns), "primary_id": names[int(enc.i[k])],
            "secondary_id": names[int(enc.j[k])], "tca_ns": int(round((t0_s + enc.tca_s[k]) * 1e9)),
            "miss_m": float(enc.miss_m[k]), "miss_r_m": float(enc.miss_rtn_m[k, 0]),
            "miss_t_m": float(enc.miss_rtn_m[k, 1]), "miss_n_m": float(enc.miss_rtn_m[k, 2]),
            "miss_xi_m": float(enc.miss_plane_m[k, 0]), "miss_zeta_m": float(enc.miss_plane_m[k, 1]),
            "relative_speed_mps": float(enc.relative_speed_mps[k]), "pc": float(pc[k]),
            "pc_status": ",".join(st.names()) or "ok",
            "kind": kinds[k] if kinds is not None else "screening",
        })
    return rows


def encounter_cdm(enc: Encounters, k: int, names: tuple[str, str], epoch, cov1_rtn_m2: np.ndarray,
                  cov2_rtn_m2: np.ndarray, pc: float, hbr_m: float, t0_s: float, created=None,
                  maneuverable: tuple[str, str] = ("YES", "N/A")):
    """A :class:`sim.io.ccsds.Cdm` for encounter ``k`` (states at the TCA, RTN covariances 3x3 -> 6x6).

    The states are rotated from keepsim's inertial frame (TEME of the scenario ``epoch``, held fixed over the
    run; see README "Forces, frames and time") to EME2000 with the IAU-76/80 matrix of that epoch
    (:func:`sim.kernels.rotations.eme2000_to_teme_matrix`, ~2 m at LEO radius), so ``REF_FRAME = EME2000`` is true.
    The RTN covariances and the relative RTN state do not depend on the inertial frame. ``created`` (default:
    the time of writing, UTC) is the CDM's CREATION_DATE.
    """

    def cov6(c3):
        c = np.zeros((6, 6))
        c[:3, :3] = c3
        return c

    tca = np.datetime64(epoch, "ns") + np.timedelta64(int(round((t0_s + enc.tca_s[k]) * 1e9)), "ns")
    rel_v = np.asarray(enc.v2[k]) - np.asarray(enc.v1[k])
    basis = rtn_basis(np.concatenate([enc.r1[k], enc.v1[k]]))
    to_eme = eme2000_to_teme_matrix(np.datetime64(epoch, "ns")).T
    objs = []
    for label, (name, r, v, c, man) in enumerate(((names[0], enc.r1[k], enc.v1[k], cov1_rtn_m2, maneuverable[0]),
                                                  (names[1], enc.r2[k], enc.v2[k], cov2_rtn_m2, maneuverable[1]))):
        objs.append(CdmObject(object_designator=name, object_name=name, r_m=to_eme @ np.asarray(r, dtype=float),
                              v_mps=to_eme @ np.asarray(v, dtype=float), cov_rtn=cov6(c), maneuverable=man,
                              catalog_name="KEEPSIM" if label == 0 else "SCENARIO", ref_frame="EME2000",
                              comments=(f"state rotated to EME2000 from keepsim's inertial frame, TEME of "
                                        f"{str(np.datetime64(epoch, 's'))} (IAU-76/80)",)))
    created = np.datetime64("now", "ns") if created is None else created
    tag = f"{names[0]}-{names[1]}-{str(tca)[:19].replace(':', '')}"
    return Cdm(tca=tca, miss_distance_m=float(enc.miss_m[k]), object1=objs[0], object2=objs[1],
               message_id=f"KEEPSIM-{tag}", creation_date=created, relative_speed_mps=float(np.linalg.norm(rel_v)),
               relative_position_rtn_m=np.asarray(enc.miss_rtn_m[k], dtype=float),
               relative_velocity_rtn_mps=basis @ rel_v, collision_probability=float(pc),
               collision_probability_method="FOSTER-1992", hbr_m=float(hbr_m))


def formation_separation_m(chief_mean: np.ndarray, deputy_mean: np.ndarray) -> np.ndarray:
    """Minimum radial-normal separation of formation pairs from mean nonsingular elements ``(n, 6)``, m."""

    chief = np.atleast_2d(chief_mean)
    roe = roe_from_mean(chief, np.atleast_2d(deputy_mean))
    return np.atleast_1d(min_rn_separation_m(roe, chief[:, 0]))
