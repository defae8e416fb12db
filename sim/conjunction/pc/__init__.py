"""Probability of collision (Pc) for a short-term encounter, in the 2-D encounter plane.

Three estimators of the same integral, the 2-D Gaussian of the relative position over the hard-body
disk (radius ``hbr_m``, the sum of both objects' radii) in the plane normal to the relative velocity:

- :func:`pc_foster_2d` - Foster's integral (Foster & Estes, NASA JSC-25898, 1992) reduced to 1-D as in
  Alfano (2005, "A numerical implementation of spherical object collision probability", J. Astronaut.
  Sci. 53(1)): along the minor axis the Gaussian is integrated analytically (erf/erfcx), along the major
  axis numerically with a vectorised adaptive Gauss-Legendre rule *in log space*, so the relative
  precision holds from Pc ~ 1 down to Pc far below the double range (``log_pc`` stays finite).
- :func:`pc_chan_2d` - Chan's series (F. K. Chan, *Spacecraft Collision Probability*, Aerospace Press
  2008, ch. 5): the disk is replaced by the equal-area disk of the isotropic problem,
  ``u = R^2/(s1 s2)``, ``v = (x/s1)^2 + (z/s2)^2``, and the isotropic integral is the non-central
  chi-square (Rician) sum ``sum_m Poisson(m; v/2) P(m+1, u/2)``, summed here to convergence in log space
  (exact when ``s1 == s2``).
- :func:`pc_monte_carlo_2d` - sampling of the relative position in the plane, Clopper-Pearson interval.

Encounter frame (NASA CARA convention, ``PcCircle``): ``y = dv/|dv|`` (``dv = v1 - v2``), ``z = (dr x dv)
/|dr x dv|``, ``x = y x z``; the combined position covariance ``cov1 + cov2`` is projected onto (x, z) and
the miss vector placed at ``(|dr|, 0)`` (states as given, no TCA refinement) or, with ``miss="tca"``, at
the linear closest approach ``(dr . x, 0)``.

Non-positive-definite covariances follow CARA's eigenvalue clipping (Hall, Hejduk & Johnson 2017,
"Remediating non-positive definite state covariances for collision probability estimation"): eigenvalues of
the 2x2 plane covariance below ``(1e-4 HBR)^2`` are raised to that level and ``PcStatus.REMEDIATED`` is
set; if the larger eigenvalue is not positive the case is ``INVALID_COVARIANCE`` (Pc NaN). Zero relative
velocity gives NaN with ``ZERO_RELATIVE_VELOCITY``. Batch kernels never raise for such per-pair trouble.
Shapes: single conjunction ``(3,)``/``(2,)`` vectors or ``(n, 3)``/``(n, 2)`` batches.

Modules: encounter frame ``sim.conjunction.pc.encounter``;
status flags, principal axes and clipping ``sim.conjunction.pc.plane``;
estimators ``sim.conjunction.pc.foster``, ``sim.conjunction.pc.chan``, ``sim.conjunction.pc.monte_carlo``;
from states ``sim.conjunction.pc.estimate``;
the ``keepsim pc`` case file ``sim.conjunction.pc.case`` and CCSDS CDM input ``sim.conjunction.pc.cdm``.

Import from here (``from sim.conjunction.pc import probability_of_collision``), never from those modules: this
face is the family's only entry (``tests/test_architecture.py``). To change how Pc is computed, change the
estimator module; :func:`probability_of_collision` is what screening (:mod:`sim.conjunction.assess`) calls.
"""

from __future__ import annotations

from sim.conjunction.pc.case import PcInputError, pc_from_case_file
from sim.conjunction.pc.cdm import pc_from_cdm_file
from sim.conjunction.pc.chan import pc_chan_2d
from sim.conjunction.pc.encounter import EncounterPlane, cov_rtn_to_eci, encounter_plane
from sim.conjunction.pc.estimate import PcResult, probability_of_collision
from sim.conjunction.pc.foster import pc_foster_2d
from sim.conjunction.pc.monte_carlo import McResult, pc_monte_carlo_2d
from sim.conjunction.pc.plane import Pc2D, PcStatus

__all__ = [
    "EncounterPlane",
    "McResult",
    "Pc2D",
    "PcInputError",
    "PcResult",
    "PcStatus",
    "cov_rtn_to_eci",
    "encounter_plane",
    "pc_chan_2d",
    "pc_foster_2d",
    "pc_from_case_file",
    "pc_from_cdm_file",
    "pc_monte_carlo_2d",
    "probability_of_collision",
]
