"""Observing the fleet: its elements as the engine knows them, or as navigation gives them to a policy.

:meth:`FleetObserver.view` is the read-only :class:`sim.engine.fleet.FleetView` a policy, a task or a plan
screen gets. With ``nav_noise`` the states carry the navigation errors of the scenario (Gaussian, per axis,
``nav_position_sigma_m`` and ``nav_velocity_sigma_mps``, drawn from each satellite's navigation stream);
without, they are the engine's own. The view's extras are the engine's telemetry: ``pending_until_ns``
(end of each satellite's last committed manoeuvre, ns; -1 none) and ``burning`` (a finite burn in progress).
"""

from __future__ import annotations

import numpy as np

from sim.engine.fleet import ACTIVE, FleetView, make_view
from sim.engine.row_memo import RowMemo
from sim.engine.state import EngineState
from sim.kernels.elements import cartesian_to_nonsingular


class FleetObserver:
    """Osculating and mean elements of the fleet in ``state`` (mean elements through ``view_mean``)."""

    def __init__(self, state: EngineState, force, config, view_mean: RowMemo) -> None:
        self.state = state
        self.force = force
        self.config = config
        self.view_mean = view_mean

    def observe(self, nav_noise: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(state_eci, osculating, mean)`` of the fleet now, (n, 6) each, NaN rows for retired satellites."""
        f = self.state.fleet
        state = f.state_eci.copy()
        active = f.status == ACTIVE
        c = self.config
        if nav_noise and (c.nav_position_sigma_m > 0 or c.nav_velocity_sigma_mps > 0):
            for k in np.flatnonzero(active):
                g = self.state.streams.navigation[k]
                state[k, :3] += g.normal(0.0, c.nav_position_sigma_m, 3) if c.nav_position_sigma_m > 0 else 0.0
                state[k, 3:] += g.normal(0.0, c.nav_velocity_sigma_mps, 3) if c.nav_velocity_sigma_mps > 0 else 0.0
        osc = np.full((len(f), 6), np.nan)
        mean = np.full((len(f), 6), np.nan)
        if np.any(active):
            osc[active] = cartesian_to_nonsingular(state[active], self.force.earth.mu_m3ps2)
            mean[active] = self.view_mean(np.flatnonzero(active), state[active])
        return state, osc, mean

    def view(self, nav_noise: bool) -> FleetView:
        """The fleet now as a read-only view, with the engine's telemetry in its extras (module docstring)."""
        st = self.state
        state, osc, mean = self.observe(nav_noise=nav_noise)
        telemetry = {"pending_until_ns": st.pending_until_ns.copy(), "burning": st.burns.burning.copy()}
        return make_view(st.fleet, st.t_ns, self.config.epoch, self.force.earth, state, osc, mean, extras=telemetry)
