"""``keepsim pc --cdm FILE.cdm``: keepsim's Pc of a CCSDS CDM beside the value the CDM itself gives.

The CDM (KVN or XML, :func:`sim.io.ccsds.read_cdm`) gives both objects' states at the TCA and their RTN
covariances; keepsim's Pc is
:func:`sim.conjunction.pc.probability_of_collision` of them (2-D, the position block of each
covariance rotated to the inertial frame of the message). The hard-body radius is ``hbr_m`` when given, else
the CDM's own: CARA's ``COMMENT HBR = 10 [m]`` or the CDM 2.0 ``HBR`` keyword of each object (summed).
"""

from __future__ import annotations

import numpy as np

from sim.conjunction.pc.encounter import cov_rtn_to_eci
from sim.conjunction.pc.estimate import probability_of_collision
from sim.conjunction.pc.plane import PcStatus
from sim.core.errors import KeepsimError
from sim.io.ccsds import format_ccsds_time, read_cdm

__all__ = ["pc_from_cdm_file"]


def _object_hbr_m(obj) -> float | None:
    raw = obj.data.get("HBR")
    if raw is None:
        return None
    text = str(raw).split("[")[0].strip()
    try:
        value = float(text)
    except ValueError:
        raise KeepsimError(f"HBR: expected a number (m), got {raw!r}") from None
    return value


def pc_from_cdm_file(path, *, hbr_m: float | None = None, method: str = "foster", strict: bool = True) -> dict:
    """Pc of the conjunction of one CDM file, JSON-ready: ``file``, ``pc`` (keepsim), ``cdm_pc`` (the CDM's
    ``COLLISION_PROBABILITY``, None if absent), ``cdm_pc_method``, ``pc_relative_difference`` (keepsim / CDM - 1),
    ``method``, ``hbr_m`` and ``hbr_source``, ``miss_distance_m`` (from the states) and ``cdm_miss_distance_m``,
    ``tca_utc``, ``status`` and ``warnings`` (unknown keywords read with ``strict=False``).

    Raises :class:`sim.io.ccsds.CcsdsFormatError` (``file:line: KEYWORD: ...``) or :class:`KeepsimError`.
    """

    cdm = read_cdm(path, strict=strict)
    o1, o2 = cdm.object1, cdm.object2
    if hbr_m is not None:
        hbr, source = float(hbr_m), "--hbr-m"
    elif cdm.hbr_m is not None:
        hbr, source = float(cdm.hbr_m), "COMMENT HBR"
    else:
        try:
            parts = [_object_hbr_m(o1), _object_hbr_m(o2)]
        except KeepsimError as exc:
            raise KeepsimError(f"{path}: {exc}") from None
        if None in parts:
            raise KeepsimError(f"{path}: HBR: the CDM gives no hard-body radius (neither 'COMMENT HBR = x [m]' nor "
                               "HBR in both objects); pass --hbr-m R (m)")
        hbr, source = float(sum(parts)), "HBR of OBJECT1 + OBJECT2"
    if not (np.isfinite(hbr) and hbr >= 0):
        raise KeepsimError(f"{path}: HBR: must be a finite radius >= 0 m, got {hbr}")
    covs = []
    for label, o in (("OBJECT1", o1), ("OBJECT2", o2)):
        if np.linalg.norm(np.cross(o.r_m, o.v_mps)) == 0:
            raise KeepsimError(f"{path}: {label}: RTN frame undefined (position parallel to velocity)")
        covs.append(cov_rtn_to_eci(o.cov_rtn[:3, :3], o.r_m, o.v_mps))
    res = probability_of_collision(o1.r_m, o1.v_mps, covs[0], o2.r_m, o2.v_mps, covs[1], hbr, method=method)
    pc = float(res.estimate.pc)
    own = cdm.collision_probability
    rel = (pc / own - 1.0) if own and np.isfinite(pc) else None
    return {"file": str(path), "tca_utc": format_ccsds_time(cdm.tca, 6), "pc": pc if np.isfinite(pc) else None,
            "cdm_pc": own, "cdm_pc_method": cdm.collision_probability_method, "pc_relative_difference": rel,
            "method": method, "hbr_m": hbr, "hbr_source": source,
            "miss_distance_m": float(np.linalg.norm(o2.r_m - o1.r_m)), "cdm_miss_distance_m": cdm.miss_distance_m,
            "status": PcStatus(int(res.estimate.status)).names(), "warnings": list(cdm.warnings)}
