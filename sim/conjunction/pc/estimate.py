"""Pc of conjunction(s) from inertial states: the encounter plane, then one estimator (Foster, Chan, MC)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sim.conjunction.pc.chan import pc_chan_2d
from sim.conjunction.pc.encounter import EncounterPlane, encounter_plane
from sim.conjunction.pc.foster import pc_foster_2d
from sim.conjunction.pc.monte_carlo import McResult, pc_monte_carlo_2d
from sim.conjunction.pc.plane import Pc2D, PcStatus

__all__ = ["PcResult", "probability_of_collision"]


@dataclass(frozen=True, eq=False)
class PcResult:
    """Pc of conjunction(s) from states: ``plane`` geometry, ``estimate`` (Pc2D or McResult)."""

    method: str
    plane: EncounterPlane
    estimate: Pc2D | McResult

    @property
    def pc(self):
        return self.estimate.pc


METHODS = ("foster", "chan", "montecarlo")
#: An eigenvalue below ``-NPD_INPUT_RTOL`` times the largest of its position covariance flags ``NPD_INPUT``
#: (rounding in a published covariance stays below it).
NPD_INPUT_RTOL = 1e-9


def npd_input(cov_m2) -> np.ndarray:
    """Whether each position covariance (the 3x3 block of a 3x3 or 6x6; batch ``(n, ...)``) has an eigenvalue
    below ``-NPD_INPUT_RTOL`` of its largest: not positive semi-definite, so the plane covariance it gives
    may be remediated (CARA's clipping) and the three estimators need not agree."""
    c = np.asarray(cov_m2, dtype=float)[..., :3, :3]
    finite = np.isfinite(c).all(axis=(-2, -1))  # a non-finite one is the plane kernels' INVALID_COVARIANCE
    c = np.where(finite[..., None, None], c, 0.0)
    w = np.linalg.eigvalsh(0.5 * (c + np.swapaxes(c, -1, -2)))
    return finite & (w[..., 0] < -NPD_INPUT_RTOL * np.abs(w[..., -1]))


def probability_of_collision(r1_m, v1_mps, cov1_m2, r2_m, v2_mps, cov2_m2, hbr_m, *, method: str = "foster",
                             miss: str = "given", rng=None, n_samples: int = 1_000_000,
                             rtol: float = 1e-10) -> PcResult:
    """2-D Pc from inertial states and covariances (``(3,)`` or ``(n, 3)``; covariances 3x3 or 6x6).

    ``method`` is ``"foster"`` (default), ``"chan"`` or ``"montecarlo"`` (one conjunction only).
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    plane = encounter_plane(r1_m, v1_mps, cov1_m2, r2_m, v2_mps, cov2_m2, miss=miss)
    if method == "montecarlo":
        if plane.miss_xz_m.ndim != 1:
            raise ValueError("method: 'montecarlo' takes one conjunction ((3,) states)")
        if plane.relative_speed_mps == 0:
            nan = float("nan")
            est = McResult(nan, nan, nan, 0, 0, 0.95, int(PcStatus.ZERO_RELATIVE_VELOCITY))
        else:
            est = pc_monte_carlo_2d(plane.miss_xz_m, plane.cov_xz_m2, hbr_m, n_samples=n_samples, rng=rng)
    elif method == "chan":
        est = pc_chan_2d(plane.miss_xz_m, plane.cov_xz_m2, hbr_m, relative_speed_mps=plane.relative_speed_mps)
    else:
        est = pc_foster_2d(plane.miss_xz_m, plane.cov_xz_m2, hbr_m,
                           relative_speed_mps=plane.relative_speed_mps, rtol=rtol)
    npd = npd_input(cov1_m2) | npd_input(cov2_m2)
    if np.any(npd):  # flag it: the caller should know the inputs were not a covariance
        if isinstance(est, McResult):
            est = dataclasses.replace(est, status=int(est.status) | int(PcStatus.NPD_INPUT))
        else:
            est = dataclasses.replace(est, status=np.where(npd, est.status | int(PcStatus.NPD_INPUT), est.status))
    return PcResult(method, plane, est)
