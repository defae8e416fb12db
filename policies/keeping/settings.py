"""What a keeping policy tells its planner: the boxes it holds and the planner's own settings.

Two records, because the two policies share one and not the other:

- :class:`KeepingBoxes`: the half-widths of the deviations a policy holds, in code names (the package's
  rule: a *box* limits a deviation; see :mod:`policies.keeping`). Each policy builds it from its own keys:
  the absolute policy from ``along_track_box_km``, ``sma_window_km``, ``ecc_window``, ``incl_window_deg``,
  ``raan_window_deg``, ``ltan_window_s``, ``ground_track_tube_m``; the relative one from ``spacing_box_km``
  and ``raan_box_deg`` (the others stay ``None``: not held).
- :class:`PlannerSettings`: the keys both policies take with the same meaning (:data:`PLANNER_PARAMS`:
  slots, the window of slots, horizons, impulse limits and the burn windows). Each policy's config
  dataclass extends it with its own keys, and each policy's ``PARAMS`` lists its own keys followed by
  :data:`PLANNER_PARAMS`.
"""

from __future__ import annotations

from dataclasses import dataclass

from policies.keeping.burn_windows import check_stations
from sim.io.schema.types import Field


@dataclass(frozen=True)
class KeepingBoxes:
    """Half-widths of the held deviations (SI; ``None``: not held).

    ``along_track_m``: the along-track deviation ``a (d alpha + cos i d raan)`` (always held); ``a_m``: the mean
    semi-major axis; ``ecc``: each e-vector component; ``i_rad``, ``raan_rad``: inclination and node;
    ``ltan_s``: the local time of the ascending node (sun-synchronous slots: against the mean Sun);
    ``ground_track_m``: the distance of the ground track from the reference's Earth-fixed track (the
    "ground-track tube" of repeat-ground-track missions).
    """

    along_track_m: float
    a_m: float | None = None
    ecc: float | None = None
    i_rad: float | None = None
    raan_rad: float | None = None
    ltan_s: float | None = None
    ground_track_m: float | None = None

    @property
    def out_of_plane(self) -> bool:
        """Whether a plane box is held (then the plans may burn normal)."""
        return any(v is not None for v in (self.i_rad, self.raan_rad, self.ltan_s, self.ground_track_m))

    def tracked(self) -> dict[str, float]:
        """The boxes by tracked-deviation name (the ``dev_*`` columns of the samples), in the columns' order."""
        out = {"along_track_m": self.along_track_m}
        for key, val in (("a_m", self.a_m), ("ex", self.ecc), ("ey", self.ecc), ("i_rad", self.i_rad),
                         ("raan_rad", self.raan_rad), ("ltan_s", self.ltan_s),
                         ("ground_track_m", self.ground_track_m)):
            if val is not None:
                out[key] = val
        return out


@dataclass(frozen=True)
class PlannerSettings:
    """The shared planner keys in SI (:data:`PLANNER_PARAMS`); the policies' configs extend this record."""

    slots_per_orbit: int
    window_orbits: int
    horizon_factor: float
    lead_orbits: float
    max_dv_per_burn_mps: float
    min_burn_spacing_s: float
    no_burn_in_eclipse: bool
    burn_mask_stations_rad: tuple[tuple[float, float, float], ...] | None

    def __post_init__(self) -> None:
        check_stations(self.burn_mask_stations_rad)


#: The keys of :class:`PlannerSettings`, as users write them (both policies' ``PARAMS`` end with these).
PLANNER_PARAMS: tuple[Field, ...] = (
    Field("slots_per_orbit", "int", "candidate burn slots per orbit, their spacing being the minimum burn spacing "
          "(0: automatic, 2 for along-track/a keeping, 4 with eccentricity or out-of-plane windows)",
          0, ge=0, le=64),
    Field("window_orbits", "int", "orbits of slots in one plan", 1, ge=1, le=20),
    Field("horizon_factor", "float", "plan horizon as a fraction of the longest cycle one correction allows",
          0.99, ge=0.1, le=1.0),
    Field("lead_orbits", "float", "orbits before a predicted box exit at which the slot window opens",
          0.5, ge=0.0, le=50.0),
    Field("max_dv_per_burn_mps", "float", "largest impulse per slot and component, m/s", 2.0, gt=0.0),
    Field("min_burn_spacing_s", "float", "minimum time from a plan's last burn to the next plan, s", 0.0, ge=0.0),
    Field("no_burn_in_eclipse", "bool", "forbid slots in the Earth's shadow", False),
    Field("burn_mask_stations_deg", "float_rows", "ground stations [latitude, longitude, minimum elevation] (geodetic, "
          "deg) over which no burn is allowed (a contact mask; give the plans more slots with window_orbits)",
          None, ge=-180.0, le=360.0, length=3),
)
