"""Floor 7, conjunctions: screening the fleet against itself and a catalogue, and assessing what it finds.

What lives here, one idea a module:

- :mod:`.screen`: the kernel, :func:`screen_grid` on sampled trajectories (radial-band filter, k-d tree, TCA
  by Hermite bisection, miss geometry), with :class:`ScreeningVolume` and :func:`band_overlap`;
- :mod:`.predict`: the trajectories it screens (:func:`predict_fleet`, with :func:`pending_impulses` applied;
  :class:`CatalogueGrid` for TLE/OMM objects) and :class:`Screener`, one screening over a horizon
  (:class:`ScreeningConfig`);
- :mod:`.assess`: what a screened encounter means: covariances (:func:`rtn_covariance_m2`), Pc
  (:func:`encounter_pc`), table rows (:func:`conjunction_rows`), CDMs (:func:`encounter_cdm`), formation pairs
  (:func:`formation_separation_m`);
- :mod:`sim.conjunction.pc`: the probability-of-collision estimators (a family of its own).

Import from here (``from sim.conjunction import Screener``), never from the modules: this face is the
family's only entry (``tests/test_architecture.py``). The screening task of a run is
:mod:`policies.avoidance`; the ``keepsim screen`` command is :mod:`sim.jobs.screen`.
"""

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
