"""Relative keeping's reference: the slots carried by their shell's common mode.

**The common mode** of a shell is the group mean of *all* its satellites' mean elements, taken as
deviations from the nominal slots (:func:`common_mode_deviation`)::

    D_a = <a - a_nom>,  D_e = <e - e_nom> (vector),  D_i = <i - i_nom>,  D_raan = circ<raan - raan_nom>,
    D_alpha,k = circ<(alpha - alpha_nom) + cos i_c (raan - raan_nom)> - cos i_c,k D_raan

(``< >`` the mean over the shell's active satellites, ``circ< >`` its circular mean; the phase term makes
the shell-mean along-track deviation ``a (d alpha + cos i d raan)`` zero). The reference of satellite k
is its nominal slot moved by the J2 rates plus that common deviation, ``ref_k = nom_k(t) + D``: the
nominal configuration offsets (each slot minus the shell's nominal mean) are the per-satellite part,
everything common is in ``D``. Because the reference carries the common a, e and i, the planner's
secular rates (``secular_rates(ref)``, the J2 rate differences ``rates(mean) - rates(ref)`` of
:func:`policies.keeping.model.j2_rate_differences`, the model-to-real time factor) are those of the common
mode itself: a shared inclination bias moves node and phase of every satellite alike and is seen as
zero differential drift (to first order in the spread, not in the bias).

**Differential drag, prograde only.** The forcing of a satellite's deviations is its along-track drag
minus a reference decay a little *below* the least drag of its shell, ``T_k - T_ref < 0`` with
``T_ref = T_max + m (T_max - <T>)`` (:func:`reference_drag_mps2`, :meth:`CommonModeReference.drag_t_mps2`):
every satellite follows a decay slower than the shell's slowest, so every keeping plan raises (no
retrograde half that lowers a low-drag satellite towards the mean only for the group raise to lift it
again), and each plan is that satellite's share of the group's drag make-up plus its spacing
correction. On average every satellite, and so the mean, then decays at ``T_ref``, which is what the
forcing assumes (measured on the 24-satellite shell: the mean's decay rate within 2 % of ``2 T_ref / n``).
The margin ``m`` (:data:`REFERENCE_MARGIN`) gives the least-drag satellite a cycle of its own instead
of leaving it to float on the steps the others' burns make in the mean (with ``m = 0`` and a plan
safety factor of 0.95 it was pushed through the front of its box in a 24-satellite, half-year run). It
changes when the Δv is spent (what is stored in the common mode delays the next group raise), not the
corrected budget. The plane's cross-wind rates stay relative to the shell mean (they have both signs
whatever is done).
"""

from __future__ import annotations

import numpy as np

from policies.keeping.model import drag_along_track_mps2
from policies.keeping.reference import orbit_plane_drag_rates, reference_mean
from sim.engine import FleetView
from sim.kernels.elements import wrap_pi

#: How much less drag than the shell's least the common mode's reference decay has, as a fraction of the mean
#: differential drag ``T_max - <T>`` (:func:`reference_drag_mps2`).
REFERENCE_MARGIN = 1.0


def circular_mean(angles_rad: np.ndarray, axis: int = 0) -> np.ndarray:
    """Circular mean ``atan2(<sin>, <cos>)`` of angles (rad) along ``axis``."""
    a = np.asarray(angles_rad, dtype=float)
    return np.arctan2(np.mean(np.sin(a), axis=axis), np.mean(np.cos(a), axis=axis))


def common_mode_deviation(mean_nonsingular: np.ndarray, nominal_nonsingular: np.ndarray) -> np.ndarray:
    """The common mode of a shell as a deviation from its nominal slots (6,), mean nonsingular elements.

    Parameters
    ----------
    mean_nonsingular : (k, 6) mean elements ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)`` of the shell's satellites now.
    nominal_nonsingular : (k, 6) their nominal slots now (moved with the J2 rates).

    Returns
    -------
    (6,) ``D = (<da>, <dex>, <dey>, <di>, circ<draan>, circ<dalpha + cos i_c draan> - cos i_c circ<draan>)``,
    with ``i_c = <i>``: ``nominal + D`` is the configuration carried by the common mode (module docstring).
    The phase entry makes the mean along-track deviation ``a (d alpha + cos i_c d raan)`` from it zero.

    Examples
    --------
    >>> nom = np.array([[6.9e6, 0, 0, 0.9, 0.0, 0.0], [6.9e6, 0, 0, 0.9, 2.0, 1.0]])
    >>> d = common_mode_deviation(nom + [100.0, 1e-5, 0.0, 3e-4, 1e-3, -2e-3], nom)
    >>> [round(float(x), 9) for x in d]
    [100.0, 1e-05, 0.0, 0.0003, 0.001, -0.002]
    """
    m, nom = np.asarray(mean_nonsingular, dtype=float), np.asarray(nominal_nonsingular, dtype=float)
    d = m - nom
    d_raan, d_alpha = wrap_pi(d[:, 4]), wrap_pi(d[:, 5])
    i_c = float(np.mean(m[:, 3]))
    raan_c = float(circular_mean(d_raan))
    along_c = float(circular_mean(d_alpha + np.cos(i_c) * d_raan))
    return np.array([np.mean(d[:, 0]), np.mean(d[:, 1]), np.mean(d[:, 2]), np.mean(d[:, 3]), raan_c,
                     along_c - np.cos(i_c) * raan_c])


def reference_drag_mps2(drag_t_mps2: np.ndarray) -> float:
    """Along-track drag ``T_ref`` the common mode is taken to decay with, m/s^2 (``T`` < 0), from a shell's (k,).

    ``T_ref = T_max + REFERENCE_MARGIN (T_max - <T>)``: a little less drag than the shell's least (``T_max``).
    Against it every satellite decays, so every keeping plan is prograde, and every satellite, the least-drag
    one included, has a parabolic cycle of its own (curvature ``3 |T_k - T_ref| >= 3 REFERENCE_MARGIN
    (T_max - <T>)``) rather than floating on the fluctuations of the mean. Prograde burns are either drag
    make-up or energy stored in the common mode (which delays the next group raise), so the margin changes
    when the Δv is spent, not the corrected budget. ``nan`` for an empty shell.
    """
    t = np.asarray(drag_t_mps2, dtype=float)
    t = t[np.isfinite(t)]
    if t.size == 0:
        return float("nan")
    t_max = float(np.max(t))
    return t_max + REFERENCE_MARGIN * (t_max - float(np.mean(t)))


def shell_keys(nominal: np.ndarray) -> np.ndarray:
    """Shell label of each satellite: same nominal mean a (to 1 m) and inclination (to 1e-6 rad)."""
    return np.array([f"{round(a)}:{round(i, 6)}" for a, i in nominal[:, [0, 3]]])


class CommonModeReference:
    """Relative keeping's reference (module docstring): ``nom_k(t) + D`` per shell, with the drag and the
    plane rates relative to the shell's.

    ``shells``: the shell label of each satellite (:func:`shell_keys`); ``shell_masks``: ``(label, mask)`` in
    order of first appearance. The node never follows the mean Sun (``ltan`` is ``None``).
    """

    ltan = None

    def __init__(self, context) -> None:
        self.atmosphere = context.atmosphere
        self.shells = shell_keys(np.asarray(context.nominal_mean, dtype=float))
        self.shell_masks = [(g, self.shells == g) for g in dict.fromkeys(self.shells)]  # order of appearance

    def mean(self, view: FleetView) -> np.ndarray:
        """Nominal slots carried by each shell's common mode, ``nom_k(t) + D`` (:func:`common_mode_deviation`)."""
        nominal = reference_mean(view.nominal_mean, view.t_s, view.earth)
        ref = nominal.copy()
        m = view.mean_nonsingular
        ok = view.active & np.all(np.isfinite(m), axis=1)
        for _g, sel in self.shell_masks:
            members = sel & ok
            if not np.any(members):
                continue
            d = common_mode_deviation(m[members], nominal[members])
            ref[sel] += d  # a shell's slots share a and i (:func:`shell_keys`): one cos i_c for all
        return ref

    def all_drag_t_mps2(self, view: FleetView) -> np.ndarray:
        """Along-track drag (n,) of every satellite at its mean elements (nominal where unknown), m/s^2."""
        mean = np.where(np.isfinite(view.mean_nonsingular), view.mean_nonsingular, view.nominal_mean)
        return drag_along_track_mps2(mean, view.cd_area_m2 / view.mass_kg, self.atmosphere, view.earth, view.t_s)

    def drag_t_mps2(self, view: FleetView, idx: np.ndarray, mean: np.ndarray) -> np.ndarray:
        """Differential along-track drag (n,) against the shell's reference decay, m/s^2 (all < 0 with a spread).

        ``T_k - T_ref`` with ``T_ref = T_max + REFERENCE_MARGIN (T_max - <T>)``, ``T_max`` the least drag of
        the shell (:func:`reference_drag_mps2`).
        """
        all_t = self.all_drag_t_mps2(view)
        ref = {g: reference_drag_mps2(all_t[sel & view.active]) for g, sel in self.shell_masks}
        out = all_t[idx] - np.array([ref[g] for g in self.shells[idx]])
        return np.where(np.isfinite(out), np.minimum(out, 0.0), 0.0)

    def plane_drag_rates(self, view: FleetView, idx: np.ndarray, mean: np.ndarray):
        """Differential plane rates: the cross-wind turns every plane of a shell alike (common mode)."""
        d_i, d_raan = orbit_plane_drag_rates(self.atmosphere, view, idx, mean)
        out_i, out_raan = d_i.copy(), d_raan.copy()
        for g in np.unique(self.shells[idx]):
            sel = self.shells[idx] == g
            out_i[sel] -= np.mean(d_i[sel])
            out_raan[sel] -= np.mean(d_raan[sel])
        return out_i, out_raan
