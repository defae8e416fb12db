"""Formation keeping of a chief/deputy pair (registry name ``formation``): the chief on absolute ground-track
keeping, the deputy on a helix in relative orbital elements with e/i-vector safety.

The policy is :class:`FormationPolicy` (:mod:`.policy`: config, chief handling, checks, break-up, engine hooks),
assembled from the deputy's ROE keeping plan (:mod:`.keeping`), the burn timing, replication and finite burns
(:mod:`.burns`), the kernels (:mod:`.model`: :func:`gauss_roe_matrix`, the safety rows) and the pair's summary
(:mod:`.summary`). It reads the scenario's ``[formation]`` section, faults and ``[policy.absolute]`` config from
the :class:`policies.base.PolicyContext` (``formation``, ``faults``, ``policy_configs``), and its separation
limit from :func:`separation_limit_m`. Import from here: ``from policies.formation import FormationPolicy``.
"""

from __future__ import annotations

from policies.formation.model import gauss_roe_matrix
from policies.formation.policy import DEFAULT_MIN_RN_SEPARATION_M, FormationPolicy, separation_limit_m

__all__ = [
    "DEFAULT_MIN_RN_SEPARATION_M",
    "FormationPolicy",
    "gauss_roe_matrix",
    "separation_limit_m",
]
