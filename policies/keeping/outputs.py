"""The held outputs of a keeping plan: which model outputs carry a box, their half-widths, their horizons.

The planner constrains some of the linear model's outputs (:data:`policies.keeping.model.OUTPUTS`: the
along-track deviation always, ``da``, the e-vector, ``di`` and ``draan`` when their boxes are held, ``di`` and
``draan`` also when the ground-track box needs them) and, with a ground-track box, rows of the cross-track
distance at :data:`policies.keeping.model.GROUND_TRACK_U_RAD`. :class:`BoxedOutputs` says which, how wide, and
over how long one correction can hold them (:meth:`BoxedOutputs.cycle_horizon` for the along-track box,
:meth:`BoxedOutputs.plane_horizon` for the plane's). :func:`tracked_deviations` gives the same deviations
as the policies report them (the ``dev_*`` columns).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policies.keeping.model import GROUND_TRACK_U_RAD, J2Coupling, ground_track_offset_m
from policies.keeping.reference import LtanReference
from policies.keeping.settings import KeepingBoxes
from sim.engine import FleetView
from sim.kernels.elements import wrap_pi

#: Longest horizon of the plane outputs (i, RAAN, LTAN, the ground-track box's plane part), s: with no curvature
#: of the free node drift the plane is held "for ever", which a year stands for (the linear model's J2 coupling
#: is exact to first order, so the horizon is not limited by the model but by what the plan has to know).
PLANE_HORIZON_MAX_S = 365.25 * 86400.0


def tracked_deviations(view: FleetView, ref: np.ndarray, boxes: KeepingBoxes, ltan: LtanReference | None
                       ) -> dict[str, np.ndarray]:
    """The deviations (n,) of the satellites' mean elements from their references ``ref`` (n, 6) that the
    boxes hold, by ``dev_*`` column name: ``along_track_m`` always, the others when their box is held;
    with the ground-track box, its largest value over the orbit (``ground_track_m``) and its RMS
    (``ground_track_rms_m``)."""
    m = view.mean_nonsingular
    d_alpha, d_raan = wrap_pi(m[:, 5] - ref[:, 5]), wrap_pi(m[:, 4] - ref[:, 4])
    along = ref[:, 0] * (d_alpha + np.cos(ref[:, 3]) * d_raan)
    out = {"along_track_m": along}
    if boxes.a_m is not None:
        out["a_m"] = m[:, 0] - ref[:, 0]
    if boxes.ecc is not None:
        out["ex"] = m[:, 1] - ref[:, 1]
        out["ey"] = m[:, 2] - ref[:, 2]
    if boxes.i_rad is not None:
        out["i_rad"] = m[:, 3] - ref[:, 3]
    if boxes.raan_rad is not None:
        out["raan_rad"] = d_raan
    if boxes.ltan_s is not None:
        out["ltan_s"] = ltan.deviation_s(m[:, 4], d_raan, view.epoch, view.t_s)
    if boxes.ground_track_m is not None:
        n = np.sqrt(view.earth.mu_m3ps2 / ref[:, 0] ** 3)
        u = np.linspace(0.0, np.pi, 36, endpoint=False)  # over half an orbit (the other half mirrors it)
        cross = ground_track_offset_m(along, m[:, 3] - ref[:, 3], d_raan, ref[:, 0], ref[:, 3], n, u, view.earth)
        out["ground_track_m"] = np.max(np.abs(cross), axis=-1)
        out["ground_track_rms_m"] = np.sqrt(np.mean(cross * cross, axis=-1))
    return out


@dataclass(frozen=True)
class BoxedOutputs:
    """The outputs a policy's plans constrain (module docstring): its ``boxes``, the ``safety`` factor its plans
    aim inside them by, and its ``horizon_factor`` (the plan horizon as a fraction of the longest cycle)."""

    boxes: KeepingBoxes
    safety: float
    horizon_factor: float

    @property
    def indices(self) -> tuple[int, ...]:
        """Indices into :data:`policies.keeping.model.OUTPUTS` of the outputs the plans constrain."""
        b = self.boxes
        out = [0]
        if b.a_m is not None:
            out.append(1)
        if b.ecc is not None:
            out += [2, 3]
        if b.i_rad is not None or b.ground_track_m is not None:
            out.append(4)
        if b.raan_rad is not None or b.ltan_s is not None or b.ground_track_m is not None:
            out.append(5)
        return tuple(out)

    def half_widths(self) -> np.ndarray:
        """Box half-widths of the constrained outputs (inf where an output only feeds the ground-track box)."""
        b = self.boxes
        raan_w = b.raan_rad
        if b.ltan_s is not None:
            ltan = b.ltan_s * 2 * np.pi / 86400.0
            raan_w = ltan if raan_w is None else min(raan_w, ltan)
        table = {0: b.along_track_m, 1: b.a_m, 2: b.ecc, 3: b.ecc, 4: b.i_rad, 5: raan_w}
        return np.array([np.inf if table[o] is None else table[o] for o in self.indices])

    def ground_track_rows(self, tracked: np.ndarray, a0: float, i0: float, lam0: float, earth) -> np.ndarray:
        """Ground-track box rows (..., 2 K) from (..., outputs) arrays: the cross-track distance at the
        :data:`policies.keeping.model.GROUND_TRACK_U_RAD` arguments of latitude with the along-track part (rows
        ``:K``, constrained over the along-track horizon) and without it (rows ``K:``, the plane's part,
        constrained over the plane horizon against the box less the along-track box's share,
        :meth:`ground_track_plane_bound`)."""
        outs = self.indices
        along, di, draan = (tracked[..., outs.index(o)] for o in (0, 4, 5))
        full = ground_track_offset_m(along, di, draan, a0, i0, lam0, GROUND_TRACK_U_RAD, earth)
        plane = ground_track_offset_m(along, di, draan, a0, i0, lam0, GROUND_TRACK_U_RAD, earth, with_along=False)
        return np.concatenate([full, plane], axis=-1)

    def ground_track_plane_bound(self, a0: float, i0: float, lam0: float, earth) -> float:
        """The ground-track box less the largest along-track part the along-track box allows (at the node), m."""
        b = self.boxes
        share = float(np.max(np.abs(ground_track_offset_m(b.along_track_m, 0.0, 0.0, a0, i0, lam0, GROUND_TRACK_U_RAD,
                                                          earth))))
        return max(b.ground_track_m - share, 0.05 * b.ground_track_m)

    def cycle_horizon(self, along_at_window_m: np.ndarray, drag_t_mps2: np.ndarray, fallback_s: float) -> np.ndarray:
        """Longest time (n,) one correction can keep the along-track deviation in the box (model time).

        With constant decay the deviation is a parabola of curvature ``3 |T|`` (T the along-track drag
        acceleration): starting at ``lambda_w``, the best burn puts the vertex on the back edge ``-W``
        and the next forward exit comes ``sqrt(2 (lambda_w + W) / (3|T|)) + sqrt(4 W / (3|T|))`` later
        (for ``lambda_w = W`` this is the parabolic cycle). The plan's horizon is that times
        ``horizon_factor``: the minimum-fuel plan over it then spends the whole box. Without drag it is
        ``fallback_s``.
        """
        w = self.safety * self.boxes.along_track_m  # the box the plan aims at
        drag = np.asarray(drag_t_mps2, dtype=float)
        curv = 3.0 * np.abs(drag)
        # a push (T > 0: less drag than the configuration) mirrors the parabola: exit at the back edge
        lam_w = np.clip(np.where(drag < 0, along_at_window_m, -np.asarray(along_at_window_m)), -w, w)
        with np.errstate(divide="ignore"):
            cycle = np.sqrt(2 * (lam_w + w) / curv) + np.sqrt(4 * w / curv)
        return np.where(curv > 0, self.horizon_factor * cycle, fallback_s)

    def plane_horizon(self, d_idot: np.ndarray, coupling: J2Coupling, along_horizon: np.ndarray, a0: float,
                      i0: float, lam0: float, earth) -> np.ndarray:
        """Horizon (n,) of the plane outputs, model s: the longest time one correction can hold them.

        A plan sets both the node's offset and (through ``di``) its rate, so the node deviation after it is a
        parabola of the free drift's curvature ``c = |d raan_dot / d i| |di/dt|`` (di/dt: the cross-wind's and
        the third bodies' inclination rate) and stays in a box ``+/- W`` for at most ``sqrt(16 W / c)``
        (vertex on one edge, both ends on the other: the local-time cycle of a sun-synchronous orbit); the
        inclination itself drifts linearly, ``2 W_i / |di/dt|``. The horizon is ``horizon_factor`` times the
        shortest of those over the held plane boxes, at most :data:`PLANE_HORIZON_MAX_S` and at least
        the along-track horizon.
        """
        half = dict(zip(self.indices, self.half_widths(), strict=True))
        idot = np.abs(np.asarray(d_idot, dtype=float))
        curv = np.abs(coupling.raan_per_i) * idot
        longest = np.full(idot.shape, np.inf)
        node_w = half.get(5, np.inf)
        if self.boxes.ground_track_m is not None:
            node_w = min(node_w, self.ground_track_plane_bound(a0, i0, lam0, earth) / (earth.re_m * abs(np.sin(i0))))
        with np.errstate(divide="ignore"):
            if np.isfinite(node_w):
                longest = np.minimum(longest, np.sqrt(16.0 * self.safety * node_w / curv))
            if np.isfinite(half.get(4, np.inf)):
                longest = np.minimum(longest, 2.0 * self.safety * half[4] / idot)
        return np.maximum(np.minimum(self.horizon_factor * longest, PLANE_HORIZON_MAX_S), along_horizon)
