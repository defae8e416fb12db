"""Pure kernels of the formation policy: the ROE Gauss matrix and the e/i safety rows (numpy only).

Arrays in, arrays out, SI (``a roe`` in metres, impulses in m/s); the planner that uses them is
:mod:`policies.formation.keeping`, the policy :mod:`policies.formation.policy`.
"""

from __future__ import annotations

import numpy as np


def gauss_roe_matrix(u_rad, n_radps: float) -> np.ndarray:
    """Change of ``a roe`` (m) per unit RTN impulse (m/s) at chief argument of latitude ``u``: (..., 6, 3).

    Near-circular Gauss variational equations in ROE form (D'Amico 2010, ch. 2), divided by the mean
    motion ``n``; checked against exact Keplerian impulses in the tests.
    """
    u = np.asarray(u_rad, dtype=float)
    c, s, z = np.cos(u), np.sin(u), np.zeros_like(u)
    rows = [[z, 2 + z, z], [-2 + z, z, z], [s, 2 * c, z], [-c, 2 * s, z], [z, z, c], [z, z, s]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2) / n_radps


def safety_rows(y: np.ndarray, e_hat: np.ndarray) -> np.ndarray:
    """``(e . a de - a da, e . a de + a da)`` from ``a roe`` (..., 6): (..., 2)."""
    proj = y[..., 2] * e_hat[0] + y[..., 3] * e_hat[1]
    return np.stack([proj - y[..., 0], proj + y[..., 0]], axis=-1)
