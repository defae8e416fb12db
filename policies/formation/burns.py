"""Burn rows to the engine's plan for the formation policy: burn times, replication, finite burns.

:class:`FormationBurns` is a mixin of :class:`policies.formation.policy.FormationPolicy` (its methods are the
policy's): the burn time of an impulse, the deputy's copies of the chief's burns (moved clear of the
deputy's committed burns, long normal parts split over successive orbits), and the conversion of burn
rows into impulses or constant-thrust RTN burns, remembering the deputy's committed burns. It uses the
policy's ``config``, ``deputy``, ``kd``, ``name``, ``reserved``, ``busy_until_ns`` and the grid of
:class:`policies.formation.keeping.DeputyKeeping`.
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import G0_MPS2
from sim.core.time import NS_PER_S
from sim.engine import BurnTable, FleetView, ImpulseTable, Plan


class FormationBurns:
    """Burn times, chief replication and rows -> plan (mixin of :class:`policies.formation.policy.FormationPolicy`)."""

    def _duration_s(self, view: FleetView, k: int, dv_mps: float) -> float:
        """Burn time of an impulse of ``dv_mps`` with satellite ``k``'s thruster (0 without a thrust level)."""
        thrust, isp, mass = float(view.thrust_n[k]), float(view.isp_s[k]), float(view.mass_kg[k])
        if not (np.isfinite(thrust) and thrust > 0) or dv_mps <= 0:
            return 0.0
        return mass * (1.0 - np.exp(-dv_mps / (isp * G0_MPS2))) * isp * G0_MPS2 / thrust

    def _interval(self, view: FleetView, row: dict) -> tuple[int, int]:
        """``(start, end)`` ns of the burn a row becomes (an impulse: its instant)."""
        k = view.ids.index(row["sat_id"])
        dv = float(np.linalg.norm([row.get("dv_r_mps", 0.0), row.get("dv_t_mps", 0.0), row.get("dv_n_mps", 0.0)]))
        half = 0.5 * self._duration_s(view, k, dv) * NS_PER_S
        return int(row["t_ns"] - half), int(row["t_ns"] + half)

    def _replicas(self, view: FleetView, chief_rows: list[dict]) -> list[dict]:
        """The deputy's copies of the chief's burns (long normal parts split, :meth:`_split_normal`)."""
        return self._split_normal(view, [dict(r, sat_id=self.deputy, kind="replicate") for r in chief_rows])

    def _clear_of_reserved(self, view: FleetView, rows: list[dict]) -> list[dict]:
        """The chief's rows moved by whole orbits (same arguments of latitude) until their replicas on the
        deputy clear the deputy's committed burns."""
        period = self._grid(view)[3]
        margin = 60 * NS_PER_S
        for k in range(64):
            moved = [dict(r, t_ns=int(r["t_ns"] + round(k * period * NS_PER_S))) for r in rows]
            spans = [self._interval(view, r) for r in self._replicas(view, moved)]
            if not any(a < e + margin and s < b + margin for a, b in spans for s, e in self.reserved):
                return moved
        return rows

    # ------------------------------------------------------------------ rows -> plan
    def _split_normal(self, view: FleetView, rows: list[dict]) -> list[dict]:
        """Deputy burns longer than ``max_burn_arc_orbits``: the normal part goes into pieces at the same
        argument of latitude on the following orbits, each enlarged by ``1 / sinc(du / 2)`` (a constant
        normal thrust over an arc ``du`` changes di by ``sinc(du / 2)`` times its dv: exact for the normal
        component). The in-plane part stays one burn (its effect on da does not depend on the arc)."""
        _, _, u_dot, period = self._grid(view)
        max_s = self.config.max_burn_arc_orbits * period
        out = []
        for r in rows:
            dv = np.array([r.get("dv_r_mps", 0.0), r.get("dv_t_mps", 0.0), r.get("dv_n_mps", 0.0)])
            if r["sat_id"] != self.deputy or dv[2] == 0.0 or self._duration_s(view, self.kd,
                                                                            float(np.linalg.norm(dv))) <= max_s:
                out.append(r)
                continue
            pieces = int(np.ceil(self._duration_s(view, self.kd, abs(dv[2])) / max_s))
            if pieces <= 1:  # the in-plane part makes it long: nothing to split
                out.append(r)
                continue
            in_plane = bool(np.hypot(dv[0], dv[1]) > 0)
            if in_plane:
                out.append(dict(r, dv_n_mps=0.0))
            piece = dv[2] / pieces
            for _ in range(2):  # the enlarged piece burns a little longer: one more pass
                half_arc = 0.5 * u_dot * self._duration_s(view, self.kd, abs(piece))
                piece = dv[2] / pieces / (np.sin(half_arc) / half_arc)
            out += [dict(r, dv_r_mps=0.0, dv_t_mps=0.0, dv_n_mps=float(piece),
                         t_ns=int(r["t_ns"] + round((j + in_plane) * period * NS_PER_S))) for j in range(pieces)]
        return out

    def _to_plan(self, view: FleetView, rows: list[dict]) -> Plan:
        """Impulses, or finite RTN burns centred on them where the thrust level needs it (a burn that
        would overlap the previous one of its satellite starts after it). The deputy's burns are
        remembered (``reserved``) so later plans keep clear of them."""
        imp, burns = [], []
        free_at: dict[str, int] = {}
        spacing_ns = int(self._grid(view)[3] / self.config.slots_per_orbit * NS_PER_S)
        for r in sorted(rows, key=lambda r: (r["sat_id"], r["t_ns"])):
            sat = r["sat_id"]
            dv = np.array([r.get("dv_r_mps", 0.0), r.get("dv_t_mps", 0.0), r.get("dv_n_mps", 0.0)])
            mag = float(np.linalg.norm(dv))
            if mag <= 0:
                continue
            duration = self._duration_s(view, view.ids.index(sat), mag)
            start = max(int(r["t_ns"] - duration / 2 * NS_PER_S), view.t_ns, free_at.get(sat, view.t_ns))
            if duration >= self.config.finite_burn_min_s:
                d = dv / mag
                burns.append({"sat_id": sat, "t_ns": start, "duration_s": duration, "thrust_n": float(view.thrust_n[
                    view.ids.index(sat)]), "attitude": "rtn", "dir_1": d[0], "dir_2": d[1], "dir_3": d[2],
                    "kind": r["kind"], "policy": self.name})
            else:
                start, duration = max(int(r["t_ns"]), free_at.get(sat, view.t_ns)), 0.0
                imp.append(dict(r, t_ns=start))
            end = start + int(np.ceil(duration * NS_PER_S))
            free_at[sat] = end + NS_PER_S
            if sat == self.deputy:
                self.reserved.append((start, end))
            if r["kind"] in ("formation", "breakup"):
                self.busy_until_ns[sat] = max(self.busy_until_ns[sat], end + spacing_ns)
        return Plan(impulses=ImpulseTable.from_rows(imp), burns=BurnTable.from_rows(burns))
