"""One sample of the fleet: the columns the recorders store (one value per satellite)."""

from __future__ import annotations

import numpy as np

from sim.engine.fleet import FleetView
from sim.kernels.frames import geodetic_lat_lon_height
from sim.kernels.sun import is_sun_synchronous, local_time_of_ascending_node_s


def _sun_synchronous(sim) -> np.ndarray:
    """Which satellites' nominal slots are sun-synchronous (:func:`sim.kernels.sun.is_sun_synchronous`:
    nominal mean node rate the Sun's mean motion within 1 %), found once per run."""
    nominal = sim.fleet.nominal_mean
    cached = getattr(sim, "_sso_mask", None)
    if cached is None or cached[0] is not nominal:
        cached = (nominal, is_sun_synchronous(nominal, sim.force.earth))
        sim._sso_mask = cached
    return cached[1]


def sample_columns(sim, view: FleetView, tracked: dict) -> dict:
    """Columns of one sample (one value per satellite), as the recorders store them.

    ``sim`` is the simulation (anything with ``fleet``, ``force.earth`` and ``config.epoch``; the sun-synchronous
    mask of its nominal slots is kept on it), ``view`` the fleet without navigation noise, ``tracked`` the
    policy's deviations (columns ``dev_<name>``).

    Besides the states, elements, mass and Δv columns, ``ltan_s`` is the mean-solar local time of the
    ascending node of the mean RAAN (:func:`sim.kernels.sun.local_time_of_ascending_node_s`), seconds of
    day in [0, 86400), for satellites whose nominal slot is sun-synchronous (nominal mean node rate the
    Sun's mean motion within 1 %, :func:`sim.kernels.sun.is_sun_synchronous`) and NaN for the others.
    """

    f = sim.fleet
    earth = sim.force.earth
    state = view.state_eci
    r = np.linalg.norm(state[:, :3], axis=1)
    if earth.earth_shape == "ellipsoid":
        _lat, _lon, alt = geodetic_lat_lon_height(state[:, :3], earth.re_m, earth.flattening)
    else:
        alt = r - earth.re_m
    cols = {"sat_id": np.asarray(f.ids, dtype=object), "status": f.status.copy(),
            "x_m": state[:, 0], "y_m": state[:, 1], "z_m": state[:, 2],
            "vx_mps": state[:, 3], "vy_mps": state[:, 4], "vz_mps": state[:, 5],
            "a_m": view.osc_nonsingular[:, 0], "ex": view.osc_nonsingular[:, 1], "ey": view.osc_nonsingular[:, 2],
            "i_rad": view.osc_nonsingular[:, 3],
            "raan_rad": view.osc_nonsingular[:, 4], "u_rad": view.osc_nonsingular[:, 5],
            "mean_a_m": view.mean_nonsingular[:, 0], "mean_ex": view.mean_nonsingular[:, 1],
            "mean_ey": view.mean_nonsingular[:, 2],
            "mean_i_rad": view.mean_nonsingular[:, 3], "mean_raan_rad": view.mean_nonsingular[:, 4],
            "mean_alpha_rad": view.mean_nonsingular[:, 5], "altitude_m": alt, "mass_kg": f.mass_kg.copy(),
            "dv_cum_mps": f.dv_cum_mps.copy(), "drag_dv_mps": f.drag_dv_mps.copy()}
    sso = _sun_synchronous(sim)
    ltan = np.full(len(f), np.nan)
    if np.any(sso):
        ltan[sso] = local_time_of_ascending_node_s(view.mean_nonsingular[sso, 4], sim.config.epoch, view.t_s)
    cols["ltan_s"] = ltan
    for name, values in tracked.items():
        cols["dev_" + name if not name.startswith("dev_") else name] = np.asarray(values, dtype=float)
    return cols
