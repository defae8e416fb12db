"""Conjunction screening on sampled trajectories: radial-band filter, spatial index, TCA, miss geometry.

The kernel :func:`screen_grid` takes every object's position and velocity on one time grid
``t_k = t_0 + k h`` (``(n_obj, n_times, 3)`` arrays, satellites first) and finds every time of closest
approach (TCA) whose miss vector lies inside the screening volume:

1. **Apogee/perigee filter** (Hoots, Crawford & Roehrich, "An analytic method to determine future close
   approaches between satellites", Celest. Mech. 33, 1984, filter 1): two objects whose radial bands
   ``[r_perigee, r_apogee]`` are farther apart than the volume's bounding radius cannot meet. Applied to the
   candidate pairs here, and by the callers before propagating a catalogue (:func:`band_overlap`).
2. **Spatial index**: at every sample a k-d tree (``scipy.spatial.cKDTree``) returns the pairs closer than
   ``R_pad = R + v_max h / 2 + m`` (``R`` the volume's bounding radius, ``v_max`` the largest relative speed,
   ``m`` the tidal margin below), so every approach within ``R`` whose TCA is within ``h/2`` of the sample is
   returned by that sample. A pair-sample is kept when the *linear* relative motion about the sample,
   ``dr + dv s`` for ``|s| <= h/2``, comes within ``R + m``. Near an encounter the relative acceleration is
   the tidal term ``|da| <= 2 mu / r^3 |dr|``, so the linear motion is wrong by at most
   ``m = mu / r^3 R_pad (h/2)^2`` (a few hundred metres for ``h = 60 s``).
3. **TCA**: the root of the range rate ``g(t) = dr . dv`` (from negative to positive) on the step that
   brackets it, found by bisection on the cubic Hermite interpolant of the relative motion (positions and
   velocities at both ends of the step; interpolation error ``h^4 / 384 |r''''|``, ~0.4 m in LEO for
   ``h = 60 s``).
4. **Miss geometry** at the TCA: the miss ``r2 - r1`` in the primary's RTN frame (CCSDS CDM convention,
   object 1 the primary), and the miss ``r1 - r2`` in the encounter plane (normal to ``v1 - v2``) on axes
   ``xi`` (the primary's radial direction projected on the plane) and ``zeta = y x xi``.

Only the primary's RTN frame decides the volume test: the pair ``(i, j)`` always has ``i < j`` and ``i`` is
the primary (callers put their satellites first). Shapes: states ``(n, m, 3)``; outputs ``(n_conj,)`` or
``(n_conj, 3)``. Objects that fail to propagate (NaN rows) are skipped at those samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.core.constants import EARTH_MU_M3PS2
from sim.kernels.frames import rtn_basis

#: Bisection steps of the TCA refinement (h / 2^52: below a nanosecond for any step).
TCA_BISECTIONS = 52
#: Primaries x objects up to which candidate pairs come from all distances at once instead of k-d trees.
DENSE_PAIRS = 20_000


@dataclass(frozen=True)
class ScreeningVolume:
    """Screening volume about the primary: an ellipsoid in its RTN frame, or a sphere.

    ``semi_axes_rtn_m`` radial, along-track and cross-track semi-axes (m), e.g. ``(500, 17e3, 20e3)``;
    or ``sphere_radius_m``. Exactly one is given.
    """

    semi_axes_rtn_m: tuple[float, float, float] | None = (500.0, 17_000.0, 20_000.0)
    sphere_radius_m: float | None = None

    def __post_init__(self) -> None:
        if self.sphere_radius_m is not None:
            object.__setattr__(self, "semi_axes_rtn_m", None)
            if not (np.isfinite(self.sphere_radius_m) and self.sphere_radius_m > 0):
                raise ValueError(f"sphere_radius_m: must be > 0 m, got {self.sphere_radius_m}")
            return
        ax = np.asarray(self.semi_axes_rtn_m, dtype=float)
        if ax.shape != (3,) or not np.all(np.isfinite(ax)) or np.any(ax <= 0):
            raise ValueError(f"semi_axes_rtn_m: expected three semi-axes > 0 m, got {self.semi_axes_rtn_m}")
        object.__setattr__(self, "semi_axes_rtn_m", tuple(float(x) for x in ax))

    @property
    def bounding_radius_m(self) -> float:
        """Radius of the smallest sphere about the primary holding the volume, m."""
        return float(self.sphere_radius_m if self.sphere_radius_m is not None else max(self.semi_axes_rtn_m))

    def normalised(self, miss_rtn_m) -> np.ndarray:
        """``sqrt(sum (x_i / a_i)^2)`` of RTN miss vectors ``(..., 3)``: <= 1 inside the volume."""
        x = np.asarray(miss_rtn_m, dtype=float)
        if self.sphere_radius_m is not None:
            return np.linalg.norm(x, axis=-1) / self.sphere_radius_m
        return np.linalg.norm(x / np.asarray(self.semi_axes_rtn_m), axis=-1)

    def contains(self, miss_rtn_m) -> np.ndarray:
        """Whether RTN miss vectors ``(..., 3)`` (m) lie inside the volume (boundary included)."""
        return self.normalised(miss_rtn_m) <= 1.0


def radial_band_m(state_eci, mu_m3ps2: float = EARTH_MU_M3PS2) -> tuple[np.ndarray, np.ndarray]:
    """Perigee and apogee radii ``a (1 -/+ e)`` of osculating orbits, m; states ``(6,)`` or ``(n, 6)``.

    Unbound orbits get an infinite apogee.
    """
    s = np.atleast_2d(np.asarray(state_eci, dtype=float))
    r, v = s[:, :3], s[:, 3:6]
    rn = np.linalg.norm(r, axis=1)
    inv_a = 2.0 / rn - np.einsum("ij,ij->i", v, v) / mu_m3ps2
    h = np.cross(r, v)
    e = np.linalg.norm(np.cross(v, h) / mu_m3ps2 - r / rn[:, None], axis=1)
    with np.errstate(divide="ignore"):
        a = 1.0 / inv_a
    rp = np.where(inv_a > 0, a * (1.0 - e), np.linalg.norm(h, axis=1) ** 2 / mu_m3ps2 / (1.0 + e))
    ra = np.where((inv_a > 0) & (e < 1.0), a * (1.0 + e), np.inf)
    if np.ndim(state_eci) == 1:
        return rp[0], ra[0]
    return rp, ra


def band_overlap(rp1_m, ra1_m, rp2_m, ra2_m, pad_m: float) -> np.ndarray:
    """Apogee/perigee filter: ``max(rp1, rp2) - min(ra1, ra2) <= pad`` (broadcast), i.e. the two radial
    bands come within ``pad_m`` of each other. False means the pair can never be closer than ``pad_m``."""
    return np.maximum(rp1_m, rp2_m) - np.minimum(ra1_m, ra2_m) <= pad_m


def hermite(p0, v0, p1, v1, h_s: float, tau) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite position and velocity at ``tau`` in [0, 1] of a step of ``h_s`` seconds.

    ``p0, v0, p1, v1`` are ``(..., 3)`` positions (m) and velocities (m/s) at both ends; ``tau`` broadcasts
    with the leading shape. Basis ``h00 = 2t^3 - 3t^2 + 1``, ``h10 = t^3 - 2t^2 + t``, ``h01 = 3t^2 - 2t^3``,
    ``h11 = t^3 - t^2``.
    """
    t = np.asarray(tau, dtype=float)[..., None]
    t2, t3 = t * t, t * t * t
    pos = (2 * t3 - 3 * t2 + 1) * p0 + (t3 - 2 * t2 + t) * h_s * v0 + (3 * t2 - 2 * t3) * p1 + (t3 - t2) * h_s * v1
    vel = ((6 * t2 - 6 * t) * p0 + (3 * t2 - 4 * t + 1) * h_s * v0 + (6 * t - 6 * t2) * p1
           + (3 * t2 - 2 * t) * h_s * v1) / h_s
    return pos, vel


def refine_tca(dr0, dv0, dr1, dv1, h_s: float, iterations: int = TCA_BISECTIONS) -> np.ndarray:
    """Fraction ``tau`` of the step at which the range rate ``dr . dv`` of the Hermite relative motion
    changes sign from negative to positive (a local minimum of the range), by bisection; ``(n,)``.

    Requires ``dr0 . dv0 < 0 <= dr1 . dv1`` for every row (``(n, 3)`` relative states at the two ends).
    """
    lo = np.zeros(len(dr0))
    hi = np.ones(len(dr0))
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        p, v = hermite(dr0, dv0, dr1, dv1, h_s, mid)
        neg = np.einsum("ij,ij->i", p, v) < 0
        lo = np.where(neg, mid, lo)
        hi = np.where(neg, hi, mid)
    return 0.5 * (lo + hi)


def miss_geometry(r1, v1, r2, v2) -> dict[str, np.ndarray]:
    """Miss vectors of conjunctions at their TCA (``(n, 3)`` inertial states of primary 1, secondary 2).

    Returns ``miss_m`` (n,), ``miss_rtn_m`` (n, 3) = ``r2 - r1`` in the primary's RTN frame,
    ``relative_speed_mps`` (n,) = ``|v1 - v2|``, ``miss_plane_m`` (n, 2) = ``r1 - r2`` on the encounter-plane
    axes (``xi``: primary's radial direction projected normal to ``y = (v1 - v2)/|v1 - v2|``;
    ``zeta = y x xi``), and ``plane_basis`` (n, 2, 3) the rows ``xi, zeta`` (inertial components).
    """
    r1, v1, r2, v2 = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (r1, v1, r2, v2))
    dr = r1 - r2
    dv = v1 - v2
    basis = rtn_basis(np.concatenate([r1, v1], axis=1))  # (n, 3, 3) rows r, t, n
    miss_rtn = np.einsum("nij,nj->ni", basis, r2 - r1)
    speed = np.linalg.norm(dv, axis=1)
    y = dv / np.where(speed > 0, speed, 1.0)[:, None]
    rhat = basis[:, 0]
    xi = rhat - np.einsum("ij,ij->i", rhat, y)[:, None] * y
    xn = np.linalg.norm(xi, axis=1)
    xi = np.where((xn > 1e-9)[:, None], xi / np.where(xn > 0, xn, 1.0)[:, None], basis[:, 2])
    zeta = np.cross(y, xi)
    plane = np.stack([xi, zeta], axis=1)
    return {"miss_m": np.linalg.norm(dr, axis=1), "miss_rtn_m": miss_rtn, "relative_speed_mps": speed,
            "miss_plane_m": np.einsum("nij,nj->ni", plane, dr), "plane_basis": plane}


@dataclass(frozen=True, eq=False)
class Encounters:
    """Closest approaches found by :func:`screen_grid` (one row each, ``i < j``; ``i`` the primary).

    ``tca_s`` is on the grid's time axis; ``r1, v1, r2, v2`` (n, 3) the states at the TCA; the miss fields
    as in :func:`miss_geometry`; ``in_volume`` whether the RTN miss is inside the screening volume.
    """

    i: np.ndarray
    j: np.ndarray
    tca_s: np.ndarray
    r1: np.ndarray
    v1: np.ndarray
    r2: np.ndarray
    v2: np.ndarray
    miss_m: np.ndarray
    miss_rtn_m: np.ndarray
    relative_speed_mps: np.ndarray
    miss_plane_m: np.ndarray
    in_volume: np.ndarray

    def __len__(self) -> int:
        return int(self.i.size)

    def select(self, mask) -> Encounters:
        return Encounters(**{k: getattr(self, k)[mask] for k in self.__dataclass_fields__})


def _empty_encounters() -> Encounters:
    z3 = np.zeros((0, 3))
    return Encounters(np.zeros(0, int), np.zeros(0, int), np.zeros(0), z3, z3, z3, z3, np.zeros(0), z3,
                      np.zeros(0), np.zeros((0, 2)), np.zeros(0, bool))


def _pairs_at(pos: np.ndarray, radius: float, n_primary: int | None) -> np.ndarray:
    """Index pairs ``(p, 2)`` with ``i < j`` closer than ``radius`` at one sample (NaN rows skipped)."""
    from scipy.spatial import cKDTree

    ok = np.flatnonzero(np.all(np.isfinite(pos), axis=1))
    if n_primary is None:
        if ok.size < 2:
            return np.zeros((0, 2), dtype=np.int64)
        pairs = cKDTree(pos[ok]).query_pairs(radius, output_type="ndarray")
        return ok[pairs] if pairs.size else np.zeros((0, 2), dtype=np.int64)
    prim, sec = ok[ok < n_primary], ok[ok >= n_primary]
    out = []
    if prim.size >= 2:
        pp = cKDTree(pos[prim]).query_pairs(radius, output_type="ndarray")
        if pp.size:
            out.append(prim[pp])
    if prim.size and sec.size:
        hits = cKDTree(pos[sec]).query_ball_point(pos[prim], radius)
        counts = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
        if counts.sum():
            jj = np.fromiter((x for h in hits for x in h), dtype=np.int64, count=int(counts.sum()))
            out.append(np.stack([np.repeat(prim, counts), sec[jj]], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 2), dtype=np.int64)


def _linear_keep(dr, dv, half: float, limit):
    """Whether the linear relative motion ``dr + dv s``, ``|s| <= half``, comes within ``limit``."""
    vv = np.einsum("...i,...i->...", dv, dv)
    s = np.clip(-np.einsum("...i,...i->...", dr, dv) / np.where(vv > 0, vv, 1.0), -half, half)
    return np.linalg.norm(dr + dv * s[..., None], axis=-1) <= limit


def _candidate_pairs_dense(r_m, v_mps, h_s, radius_m, n_primary, mu_m3ps2, block: int = 256) -> np.ndarray:
    """:func:`candidate_pairs` for few primaries: every primary-object distance, vectorised over samples."""
    n, m, _ = r_m.shape
    half = 0.5 * h_s
    out = []
    jj = np.arange(n)
    for k0 in range(0, m, block):
        rb, vb = r_m[:, k0:k0 + block], v_mps[:, k0:k0 + block]
        with np.errstate(invalid="ignore"):
            vmax = np.nanmax(np.linalg.norm(vb, axis=2), initial=0.0)
            rmin = np.nanmin(np.linalg.norm(rb, axis=2), initial=np.inf)
        if not np.isfinite(rmin):
            continue
        tidal = mu_m3ps2 / rmin**3
        pad = radius_m + 2.0 * vmax * half
        pad += tidal * pad * half**2
        margin = tidal * pad * half**2 + 1.0
        sq = np.einsum("nkc,nkc->nk", rb, rb)
        d2 = sq[:n_primary, None] + sq[None] - 2.0 * np.einsum("ikc,jkc->ijk", rb[:n_primary], rb)  # (n_p, n, mb)
        near = d2 <= pad * pad
        near &= (jj[None, :] > np.arange(n_primary)[:, None])[..., None]
        i, j, k = np.nonzero(near)
        if not i.size:
            continue
        keep = _linear_keep(rb[j, k] - rb[i, k], vb[j, k] - vb[i, k], half, radius_m + margin)
        if np.any(keep):
            out.append(np.stack([i[keep], j[keep], k[keep] + k0], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 3), dtype=np.int64)


def candidate_pairs(r_m: np.ndarray, v_mps: np.ndarray, h_s: float, radius_m: float, *,
                    n_primary: int | None = None, mu_m3ps2: float = EARTH_MU_M3PS2) -> np.ndarray:
    """Pair-samples ``(p, 3)`` = ``(i, j, k)`` whose linear relative motion about sample ``k`` comes within
    ``radius_m`` (plus the tidal margin) in ``|t - t_k| <= h/2`` (steps 2 of the module docstring).

    ``r_m``, ``v_mps`` : (n, m, 3) positions and velocities on a grid of step ``h_s``. ``n_primary``: only
    pairs with ``i < n_primary`` (the first ``n_primary`` objects are the primaries); None: all pairs.
    """
    n, m, _ = r_m.shape
    if n_primary is not None and n_primary * n <= DENSE_PAIRS:
        return _candidate_pairs_dense(r_m, v_mps, h_s, radius_m, n_primary, mu_m3ps2)
    speed = np.linalg.norm(v_mps, axis=2)
    rad = np.linalg.norm(r_m, axis=2)
    out = []
    half = 0.5 * h_s
    for k in range(m):
        vk = speed[:, k]
        if n_primary is None:
            vrel = 2.0 * np.nanmax(vk, initial=0.0)
        else:
            vrel = np.nanmax(vk[:n_primary], initial=0.0) + np.nanmax(vk, initial=0.0)
        rmin = np.nanmin(rad[:, k], initial=np.inf)
        if not np.isfinite(rmin):
            continue
        tidal = mu_m3ps2 / rmin**3
        pad = radius_m + vrel * half
        pad += tidal * pad * half**2
        margin = tidal * pad * half**2 + 1.0
        pairs = _pairs_at(r_m[:, k], pad, n_primary)
        if not pairs.size:
            continue
        i, j = pairs.min(axis=1), pairs.max(axis=1)
        keep = _linear_keep(r_m[j, k] - r_m[i, k], v_mps[j, k] - v_mps[i, k], half, radius_m + margin)
        if np.any(keep):
            out.append(np.stack([i[keep], j[keep], np.full(int(keep.sum()), k)], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 3), dtype=np.int64)


def screen_grid(r_m: np.ndarray, v_mps: np.ndarray, t_s: np.ndarray, volume: ScreeningVolume, *,
                n_primary: int | None = None, band_m: tuple[np.ndarray, np.ndarray] | None = None,
                exclude=None, keep_outside: bool = False, mu_m3ps2: float = EARTH_MU_M3PS2) -> Encounters:
    """Every closest approach inside ``volume`` among objects sampled on a uniform grid.

    Parameters
    ----------
    r_m, v_mps : (n, m, 3) inertial positions (m) and velocities (m/s) at ``t_s``.
    t_s : (m,) uniform grid, s (m >= 2).
    volume : the screening volume (about the primary, object ``i`` of each pair).
    n_primary : screen only pairs involving one of the first ``n_primary`` objects (None: all pairs).
    band_m : optional ``(r_perigee, r_apogee)`` (n,) for the apogee/perigee filter of candidate pairs.
    exclude : optional iterable of ``(i, j)`` pairs not to screen (e.g. formations, assessed elsewhere).
    keep_outside : also return approaches closer than the bounding radius but outside the volume.

    Returns
    -------
    :class:`Encounters`, sorted by TCA. TCAs within a step of the grid's ends are found only when the
    range rate changes sign inside the grid (an approach still closing at the end is not returned).
    """
    r_m = np.asarray(r_m, dtype=float)
    v_mps = np.asarray(v_mps, dtype=float)
    t = np.asarray(t_s, dtype=float)
    if r_m.ndim != 3 or r_m.shape[2] != 3 or v_mps.shape != r_m.shape or t.shape != (r_m.shape[1],):
        raise ValueError(f"r_m, v_mps, t_s: expected (n, m, 3), (n, m, 3), (m,), got {r_m.shape}, "
                         f"{v_mps.shape}, {t.shape}")
    if t.size < 2:
        raise ValueError(f"t_s: need at least 2 samples, got {t.size}")
    h = float(t[1] - t[0])
    if not h > 0 or not np.allclose(np.diff(t), h, rtol=1e-9, atol=1e-9):
        raise ValueError("t_s: must be a uniform increasing grid (s)")
    radius = volume.bounding_radius_m
    cand = candidate_pairs(r_m, v_mps, h, radius, n_primary=n_primary, mu_m3ps2=mu_m3ps2)
    if band_m is not None and len(cand):
        rp, ra = (np.asarray(b, dtype=float) for b in band_m)
        cand = cand[band_overlap(rp[cand[:, 0]], ra[cand[:, 0]], rp[cand[:, 1]], ra[cand[:, 1]], radius)]
    if exclude is not None and len(cand):
        ex = {(min(a, b), max(a, b)) for a, b in exclude}
        if ex:
            cand = cand[[(int(a), int(b)) not in ex for a, b, _ in cand]]
    if not len(cand):
        return _empty_encounters()
    i, j, k = cand.T
    g = np.einsum("ij,ij->i", r_m[j, k] - r_m[i, k], v_mps[j, k] - v_mps[i, k])
    seg = np.where(g < 0, k, k - 1)
    ok = (seg >= 0) & (seg < t.size - 1)
    keys = np.unique(np.stack([i[ok], j[ok], seg[ok]], axis=1), axis=0)
    if not len(keys):
        return _empty_encounters()
    i, j, s = keys.T
    p0, q0 = r_m[i, s], r_m[j, s]
    p1, q1 = r_m[i, s + 1], r_m[j, s + 1]
    u0, w0 = v_mps[i, s], v_mps[j, s]
    u1, w1 = v_mps[i, s + 1], v_mps[j, s + 1]
    dr0, dv0, dr1, dv1 = q0 - p0, w0 - u0, q1 - p1, w1 - u1
    bracket = (np.einsum("ij,ij->i", dr0, dv0) < 0) & (np.einsum("ij,ij->i", dr1, dv1) >= 0)
    bracket &= np.all(np.isfinite(dr0) & np.isfinite(dr1) & np.isfinite(dv0) & np.isfinite(dv1), axis=1)
    if not np.any(bracket):
        return _empty_encounters()
    sel = np.flatnonzero(bracket)
    i, j, s = i[sel], j[sel], s[sel]
    tau = refine_tca(dr0[sel], dv0[sel], dr1[sel], dv1[sel], h)
    r1, v1 = hermite(p0[sel], u0[sel], p1[sel], u1[sel], h, tau)
    r2, v2 = hermite(q0[sel], w0[sel], q1[sel], w1[sel], h, tau)
    geo = miss_geometry(r1, v1, r2, v2)
    inside = volume.contains(geo["miss_rtn_m"])
    keep = inside | (keep_outside & (geo["miss_m"] <= radius))
    order = np.argsort((t[s] + tau * h)[keep], kind="stable")
    idx = np.flatnonzero(keep)[order]
    return Encounters(i=i[idx], j=j[idx], tca_s=(t[s] + tau * h)[idx], r1=r1[idx], v1=v1[idx], r2=r2[idx],
                      v2=v2[idx], miss_m=geo["miss_m"][idx], miss_rtn_m=geo["miss_rtn_m"][idx],
                      relative_speed_mps=geo["relative_speed_mps"][idx], miss_plane_m=geo["miss_plane_m"][idx],
                      in_volume=inside[idx])
