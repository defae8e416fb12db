"""sim.conjunction.screen."""

from __future__ import annotations

from sim.conjunction.assess import (
    conjunction_rows,
    encounter_cdm,
    encounter_pc,
    formation_separation_m,
    rtn_covariance_m2,
)
from sim.conjunction.predict import CatalogueGrid, Screener, ScreeningConfig, pending_impulses, predict_fleet
from sim.conjunction.screen import ScreeningVolume, band_overlap, hermite, miss_geometry, radial_band_m, screen_grid

__all__ = [
    "CatalogueGrid",
    "Screener",
    "ScreeningConfig",
    "ScreeningVolume",
    "band_overlap",
    "conjunction_rows",
    "encounter_cdm",
    "encounter_pc",
    "formation_separation_m",
    "hermite",
    "miss_geometry",
    "pending_impulses",
    "predict_fleet",
    "radial_band_m",
    "rtn_covariance_m2",
    "screen_grid",
]
