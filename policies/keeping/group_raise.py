"""The group raise of relative keeping and its accounting: Hohmann pairs, spacing shares, band cycles.

When a shell's common mode reaches the floor of its altitude band, relative keeping raises the whole group
(:meth:`policies.keeping.relative.RelativePolicy.check`): one Hohmann pair per satellite
(:func:`hohmann_pair_dv_mps`), each taking its satellite to the raised common mode plus the relative
semi-major axis that starts its next spacing cycle (:func:`raise_spacing_offset_m`). :func:`band_cycles`
measures the long-run keeping rate of such a policy over whole band cycles (raise to raise).
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import JULIAN_YEAR_S
from sim.core.time import NS_PER_S


def raise_spacing_offset_m(along_m, drag_t_mps2, rate_mps, n_radps: float, half_width_m: float) -> np.ndarray:
    """Relative semi-major axis (n,) a raise should leave each satellite with, m (the spacing correction).

    After the raise the along-track deviation from the raised common mode is (Baranov eq. 1-8: the
    Keplerian drift ``-(3/2) n da`` and the constant along-track forcing ``T``)::

        lambda(t) = lambda_0 + (v_J2 - 3/2 n da) t - 3/2 T t^2

    For ``T < 0`` (more drag than the reference) the parabola opens forwards; the longest cycle puts its
    vertex on the back edge ``-W``: ``v_0 = -2 sqrt(3/2 |T| (lambda_0 + W))``, i.e.
    ``da = (v_J2 - v_0) / (3/2 n)`` (the cycle :meth:`policies.keeping.outputs.BoxedOutputs.cycle_horizon`
    plans). ``T > 0`` is the mirror image; ``T = 0`` stops the drift (``v_0 = 0``).

    Parameters
    ----------
    along_m : (n,) along-track deviation when the raise acts, m (clipped to ``[-W, W]``).
    drag_t_mps2 : (n,) along-track forcing ``T`` relative to the reference, m/s^2.
    rate_mps : (n,) ``v_J2 = r0 (d alpha_dot + cos i d raan_dot)`` of the non-Keplerian secular rate
        differences, m/s.
    n_radps : mean motion of the common mode, rad/s.
    half_width_m : ``W``, the half-width the cycle may use, m.

    Examples
    --------
    >>> float(raise_spacing_offset_m([0.0], [0.0], [0.0], 1.1e-3, 1e4)[0])
    0.0
    >>> bool(raise_spacing_offset_m([0.0], [-1e-8], [0.0], 1.1e-3, 1e4)[0] > 0)  # more drag: start high
    True
    """
    lam = np.clip(np.asarray(along_m, dtype=float), -half_width_m, half_width_m)
    t = np.asarray(drag_t_mps2, dtype=float)
    c = 1.5 * np.abs(t)
    v0 = np.where(t < 0, -2.0 * np.sqrt(c * (lam + half_width_m)), 2.0 * np.sqrt(c * (half_width_m - lam)))
    v0 = np.where(t == 0, 0.0, v0)
    return (np.asarray(rate_mps, dtype=float) - v0) / (1.5 * n_radps)


def hohmann_pair_dv_mps(r1_m, r2_m, mu_m3ps2: float) -> tuple[np.ndarray, np.ndarray]:
    """Tangential Δv (n,) of the two burns of a Hohmann transfer between circular radii, m/s (signed).

    ``dv_1 = v_1 (sqrt(2 r_2 / (r_1 + r_2)) - 1)``, ``dv_2 = v_2 (1 - sqrt(2 r_1 / (r_1 + r_2)))``
    (Vallado, *Fundamentals of Astrodynamics*, 4th ed., sec. 6.3.1, the Hohmann transfer); to first order in
    ``da = r_2 - r_1`` each is ``(n/4) da``.

    Examples
    --------
    >>> dv1, dv2 = hohmann_pair_dv_mps([6.9e6], [6.91e6], 3.986004418e14)
    >>> n = (3.986004418e14 / 6.905e6**3) ** 0.5
    >>> bool(abs(dv1[0] + dv2[0] - n / 2 * 1e4) < 1e-3)
    True
    """
    r1, r2 = np.asarray(r1_m, dtype=float), np.asarray(r2_m, dtype=float)
    s = r1 + r2
    dv1 = np.sqrt(mu_m3ps2 / r1) * (np.sqrt(2.0 * r2 / s) - 1.0)
    dv2 = np.sqrt(mu_m3ps2 / r2) * (1.0 - np.sqrt(2.0 * r1 / s))
    return dv1, dv2


def band_cycles(manoeuvres, sat_ids, duration_s: float) -> dict:
    """The long-run keeping rate of a shell measured over its whole band cycles.

    A band cycle runs from the start of one group raise to the start of the next (the shell descends through
    the whole band and is raised once); the Δv the shell's satellites spend in it, per satellite, divided by
    its length, is the rate of a policy with a band that does not depend on where the run ends (the
    cycle's start and end states are the same: the top of the band). Raises are the executed
    ``group_raise`` rows; burns closer than a day belong to one raise.

    Returns ``{"band_cycles_complete": k, "dv_per_band_cycle_per_sat_mps": [...], "band_cycle_days": [...],
    "dv_per_sat_per_year_over_band_cycles_mps": rate or None}`` (None with fewer than two raises).
    """

    empty = {"band_cycles_complete": 0, "dv_per_band_cycle_per_sat_mps": [], "band_cycle_days": [],
             "dv_per_sat_per_year_over_band_cycles_mps": None}
    if manoeuvres is None or not len(manoeuvres) or not len(sat_ids):
        return empty
    m = manoeuvres[manoeuvres["sat_id"].isin(list(sat_ids))]
    if "status" in m:
        m = m[m["status"] == "executed"]
    t_raise = np.sort(m.loc[m["kind"] == "group_raise", "t_ns"].to_numpy(dtype=np.int64))
    if t_raise.size == 0:
        return empty
    starts = t_raise[np.r_[True, np.diff(t_raise) > 86_400 * NS_PER_S]]
    if starts.size < 2:
        return empty
    t = m["t_ns"].to_numpy(dtype=np.int64)
    dv = m["dv_mps"].to_numpy(dtype=float)
    per_cycle = [float(dv[(t >= t0) & (t < t1)].sum()) / len(sat_ids) for t0, t1 in zip(starts[:-1], starts[1:],
                                                                                         strict=True)]
    days = [float(t1 - t0) / NS_PER_S / 86400.0 for t0, t1 in zip(starts[:-1], starts[1:], strict=True)]
    rate = sum(per_cycle) / (sum(days) * 86400.0 / JULIAN_YEAR_S)
    return {"band_cycles_complete": len(days), "dv_per_band_cycle_per_sat_mps": per_cycle, "band_cycle_days": days,
            "dv_per_sat_per_year_over_band_cycles_mps": rate}
