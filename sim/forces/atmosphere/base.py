"""The atmosphere protocol and the local log-density fit the integrator uses.

The numerical propagator does not call an atmosphere model inside its right-hand side. Instead each
satellite carries a *local fit* of log-density in altitude over the altitude range it spans during
the next propagation segment,

    ln rho(h) = c0 + c1 (h - h_ref) + c2 (h - h_ref)^2,

refreshed by the engine whenever the satellite leaves the range the fit was made for or the model's
inputs change (solar activity, day of year). For the exponential model the fit is exact
(c2 = 0). For tabulated and NRLMSIS models the fit error over a near-circular orbit's altitude span
is a fraction of a per cent for NRLMSIS profiles; across the kinks of the Vallado table it reaches
1-3 % below 250 km (see ``tests/forces/test_atmosphere.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class LocalFit:
    """Per-satellite fit ``ln rho = c0 + c1 (h - h_ref_m) + c2 (h - h_ref_m)^2`` (arrays of shape (n,)).

    ``valid_lo_m``/``valid_hi_m`` is the altitude range the fit was made for; ``valid_until_s`` the
    time (seconds since the scenario epoch) after which the model inputs change and it must be redone.
    """

    h_ref_m: np.ndarray
    c0: np.ndarray
    c1_per_m: np.ndarray
    c2_per_m2: np.ndarray
    valid_lo_m: np.ndarray
    valid_hi_m: np.ndarray
    valid_until_s: float = np.inf

    def density_kgpm3(self, altitude_m: np.ndarray) -> np.ndarray:
        """Evaluate the fit at altitudes of shape (n,) or (n, k)."""
        h = np.asarray(altitude_m, dtype=float)
        shape = (-1,) + (1,) * (h.ndim - 1)
        d = h - self.h_ref_m.reshape(shape)
        return np.exp(self.c0.reshape(shape) + d * (self.c1_per_m.reshape(shape)
                                                    + d * self.c2_per_m2.reshape(shape)))


@runtime_checkable
class Atmosphere(Protocol):
    """What keepsim needs of an atmosphere model.

    ``t_s`` is seconds since the scenario epoch (the model knows the epoch). Densities are kg/m^3,
    altitudes metres above the Earth shape the run uses.
    """

    name: str

    def density_kgpm3(self, altitude_m: np.ndarray, t_s: float = 0.0) -> np.ndarray:
        """Density at the altitudes (any shape) at time ``t_s`` (horizontal mean for 3-D models)."""
        ...

    def local_fit(self, h_lo_m: np.ndarray, h_hi_m: np.ndarray, t_s: float = 0.0) -> LocalFit:
        """Fit over ``[h_lo_m, h_hi_m]`` per satellite (arrays of shape (n,)) valid from ``t_s``."""
        ...


def fit_log_density(density_fn, h_lo_m, h_hi_m, n_nodes: int = 9, min_span_m: float = 2000.0,
                    valid_until_s: float = np.inf) -> LocalFit:
    """Least-squares quadratic fit of ln(density_fn(h)) on Chebyshev nodes of each [h_lo, h_hi].

    ``density_fn`` maps an (n, n_nodes) array of altitudes to densities. Spans narrower than
    ``min_span_m`` are widened symmetrically so the slope stays well determined.
    """
    lo = np.atleast_1d(np.asarray(h_lo_m, dtype=float))
    hi = np.atleast_1d(np.asarray(h_hi_m, dtype=float))
    mid = 0.5 * (lo + hi)
    half = np.maximum(0.5 * (hi - lo), 0.5 * min_span_m)
    lo, hi = mid - half, mid + half
    k = np.arange(n_nodes)
    x = np.cos(np.pi * (k + 0.5) / n_nodes)[None, :]  # Chebyshev nodes in [-1, 1]
    h = mid[:, None] + half[:, None] * x
    y = np.log(np.maximum(density_fn(h), 1e-300))
    # Normalised quadratic fit y = b0 + b1 x + b2 x^2 per row (same design matrix for all rows).
    design = np.stack([np.ones_like(x[0]), x[0], x[0] ** 2], axis=1)
    coef, *_ = np.linalg.lstsq(design, y.T, rcond=None)
    b0, b1, b2 = coef
    return LocalFit(h_ref_m=mid, c0=b0, c1_per_m=b1 / half, c2_per_m2=b2 / half**2,
                    valid_lo_m=lo, valid_hi_m=hi, valid_until_s=valid_until_s)
