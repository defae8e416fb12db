"""policies.formation.policy."""

from __future__ import annotations

from policies.formation.policy import FormationPolicy, gauss_roe_matrix

__all__ = [
    "FormationPolicy",
    "gauss_roe_matrix",
]
