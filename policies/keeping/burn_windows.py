"""Burn windows of the keeping plans: no burns in the Earth's shadow, none over a masked ground station.

A keeping plan's candidate slots are fixed in the reference's phase (:class:`policies.keeping.model.Grid`);
a window says which of them may hold an impulse. The satellite's place at a slot is taken on its mean
circular orbit (:func:`sim.kernels.elements.mean_circular_position_eci`, ~10 km), which is what a window at
this level needs: the Earth's cylindrical shadow (:mod:`sim.kernels.shadow`) and the elevation masks of
ground stations (:mod:`sim.kernels.stations`).
"""

from __future__ import annotations

import numpy as np

from sim.core.errors import ConfigError
from sim.kernels.elements import mean_circular_position_eci
from sim.kernels.shadow import in_earth_shadow
from sim.kernels.stations import over_stations


def check_stations(stations) -> None:
    """Latitude in [-90, 90] deg and elevation mask in [0, 90) deg of each masked station (SI rows)."""
    for row in stations or ():
        lat, _lon, mask = np.rad2deg(row)
        if not -90.0 <= lat <= 90.0 or not 0.0 <= mask < 90.0:
            raise ConfigError("burn_mask_stations_deg", "each station is [latitude in [-90, 90], longitude, "
                              f"minimum elevation in [0, 90)] deg, got {[round(float(v), 6) for v in np.rad2deg(row)]}")


def windows_configured(config) -> bool:
    return bool(config.no_burn_in_eclipse or config.burn_mask_stations_rad)


def allowed_slots(config, epoch: np.datetime64, t_s: np.ndarray, mean_nonsingular: np.ndarray, earth,
                  slot_u_rad: np.ndarray) -> np.ndarray:
    """Which slots (k,) at times ``t_s`` (k,) and mean arguments of latitude ``slot_u_rad`` (k,) of a satellite
    with mean elements ``mean_nonsingular`` (6,) are outside the shadow (``no_burn_in_eclipse``) and every station's
    mask (``burn_mask_stations_rad``)."""
    allowed = np.ones(np.size(t_s), dtype=bool)
    if config.no_burn_in_eclipse:
        allowed &= ~in_earth_shadow(epoch, t_s, mean_nonsingular, earth, slot_u_rad)
    if config.burn_mask_stations_rad:
        r = mean_circular_position_eci(mean_nonsingular, slot_u_rad)
        allowed &= ~over_stations(r, epoch, t_s, np.array(config.burn_mask_stations_rad), earth)
    return allowed


def first_allowed_pair(allowed: np.ndarray | None, slots_per_orbit: int) -> int:
    """First slot ``j`` with ``j`` and ``j + slots_per_orbit / 2`` (half an orbit later) both allowed, for
    the fallback's tangential pair; 0 if there is none (the fallback then ignores the windows)."""
    if allowed is None or slots_per_orbit % 2:
        return 0
    half = slots_per_orbit // 2
    ok = np.flatnonzero(allowed[:-half] & allowed[half:]) if allowed.size > half else np.array([], dtype=int)
    return int(ok[0]) if ok.size else 0
