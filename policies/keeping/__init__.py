"""policies.keeping.model."""

from __future__ import annotations

from policies.keeping.absolute import NODE_CALIBRATION_S, AbsolutePolicy, reference_mean
from policies.keeping.model import (
    Grid,
    J2Coupling,
    along_track_drift,
    deviation_state,
    drag_along_track_mps2,
    free_drift,
    ground_track_offset_m,
    j2_rate_differences,
)
from policies.keeping.relative import band_cycles, common_mode_deviation, hohmann_pair_dv_mps, raise_spacing_offset_m

__all__ = [
    "AbsolutePolicy",
    "Grid",
    "J2Coupling",
    "NODE_CALIBRATION_S",
    "along_track_drift",
    "band_cycles",
    "common_mode_deviation",
    "deviation_state",
    "drag_along_track_mps2",
    "free_drift",
    "ground_track_offset_m",
    "hohmann_pair_dv_mps",
    "j2_rate_differences",
    "raise_spacing_offset_m",
    "reference_mean",
]
