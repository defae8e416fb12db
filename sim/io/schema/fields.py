"""The scenario file format as data: every section, every key, its type, unit, range, default and doc.

Adding a key is one :class:`Field` line in its section's table; adding a section is one
:class:`Section` entry in :data:`SECTIONS`. The loader (:mod:`sim.io.scenario.loader`) walks these tables, and
the README's reference of the format is generated from them (:func:`describe_markdown`).

Units live in the key names. A key is declared as users usually write it (``altitude_km``); its unit
suffix (looked up in :data:`UNITS`) defines the unit, the loader converts the value to SI and stores it
under the SI twin (``altitude_m``), which is accepted as input too (giving both is an error). Ranges
and defaults are written in the declared unit. Keys without a known suffix are dimensionless. The range of a
physical quantity (mu, Re, the Earth's rotation, J2, altitudes, areas, mass, thrust, Isp, the exponential
atmosphere) is its plausible range, :data:`sim.core.plausible.PLAUSIBLE`, shared with every other reader; a value
outside it is refused with the reason (most likely a unit mistake).

Validation that one field cannot do alone (propellant below the wet mass, planes dividing the total)
is a *check*: a function ``check(v, ctx) -> [(si_key, message)]`` of the section's SI values ``v``
(``None`` where absent or invalid) and ``ctx`` (``{"force_model": values, ...}``, earlier sections).

The building blocks (:class:`Field`, :class:`Section`, :data:`UNITS`) live in :mod:`sim.io.schema.types`,
the checks and limits in :mod:`sim.io.schema.checks`; this module declares the tables and re-exports both.
"""

from __future__ import annotations

from sim.core.constants import (
    DEFAULT_CR,
    EARTH_FLATTENING,
    EARTH_J2,
    EARTH_MU_M3PS2,
    EARTH_RE_M,
    EARTH_ROTATION_RADPS,
    JULIAN_YEAR_S,
)
from sim.core.plausible import MAX_ALTITUDE_M, MIN_ALTITUDE_M, PLAUSIBLE
from sim.io.schema.checks import (
    MAX_FLEET_SATELLITES,
    at_most,
    cartesian_osculating,
    cycle_range,
    distinct_chief_deputy,
    exponential_density,
    infer_element_set,
    near_circular,
    nonempty_id,
    osculating_eccentricity,
    outage_order,
    plane_bias,
    policy_kind,
    propellant_below_mass,
    run_span,
    satellite_bias,
    satellite_finish,
    satellite_orbit,
    shell_bias,
    sphere_replaces_box,
    thrust_acceleration,
    walker_geometry,
    zonals_need_j2,
)
from sim.io.schema.types import KINDS, NO_UNIT, REQUIRED, UNITS, Field, Section, Unit, split_unit, unit_of

__all__ = [
    # building blocks (sim.io.schema.types), limits (sim.core.plausible, sim.io.schema.checks) and the one public
    # helper of the checks
    "KINDS", "NO_UNIT", "REQUIRED", "UNITS", "Field", "Section", "Unit", "split_unit", "unit_of",
    "MAX_ALTITUDE_M", "MAX_FLEET_SATELLITES", "MIN_ALTITUDE_M", "osculating_eccentricity",
    # the tables
    "SCENARIO", "FORCE_MODEL", "SPACECRAFT", "SHELLS", "PLANE_BIASES", "SATELLITES", "IMPORTS", "POLICY", "OUTPUT",
    "EXECUTION_ERRORS", "NAVIGATION", "FAULTS", "REENTRY", "SCREENING", "FORMATION", "SECTIONS",
    "SECTION_BY_NAME", "describe_markdown",
]

# -- the tables ---------------------------------------------------------------------------------------
F = Field
#: Factor from km to m, for the plausible ranges (in SI) of keys declared in km.
KM = UNITS["km"].to_si
_EXP = (("atmosphere", ("exponential",)),)
_MSIS = (("atmosphere", ("nrlmsis",)),)
_WALKER = (("kind", ("walker-delta", "walker-star")),)
_SSO = (("kind", ("sun-synchronous",)),)
_KEP_NS = (("element_set", ("keplerian", "nonsingular")),)
_KEP = (("element_set", ("keplerian",)),)
_NS = (("element_set", ("nonsingular",)),)
_CART = (("element_set", ("cartesian",)),)

SCENARIO = Section("scenario", "Name, start epoch, span and random seed of the run.", (
    F("name", "str", "Run name used in output file names (default: the file's stem)."),
    F("epoch_utc", "epoch", "Start epoch, ISO-8601 UTC with a trailing Z.", REQUIRED),
    F("duration_days", "float", "Simulated span.", REQUIRED, gt=0, le=100 * JULIAN_YEAR_S / 86400.0),
    F("seed", "int", "Seed of the run's random generator (spreads, injection errors, noise, faults).", 0,
      ge=0),
), required=True, checks=(nonempty_id("name"), run_span))

FORCE_MODEL = Section("force_model", "Gravity, drag, atmosphere and the Earth constants.", (
    F("j2", "bool", "J2 zonal harmonic on.", True),
    F("zonals_max_degree", "int", "Highest zonal harmonic J_n used (2: J2 only; needs j2).", 2, ge=2, le=6),
    F("drag", "bool", "Atmospheric drag on.", True),
    F("fidelity", "str", "Propagation: numerical (heyoka Taylor integration, the reference) or mean "
      "(semi-analytic mean elements with J2 secular rates and averaged drag, for long sweeps; groups of "
      "fewer than 16 satellites on one clock, e.g. one catching up after its own burn, stay numerical).",
      "numerical",
      choices=("numerical", "mean")),
    F("earth_shape", "str", "Altitude above a sphere of radius re_m or above the ellipsoid.", "sphere",
      choices=("sphere", "ellipsoid")),
    F("mu_m3ps2", "float", "Earth's gravitational parameter.", EARTH_MU_M3PS2, **PLAUSIBLE["mu_m3ps2"].bounds()),
    F("re_m", "float", "Earth's equatorial radius.", EARTH_RE_M, **PLAUSIBLE["re_m"].bounds()),
    F("j2_value", "float", "Value of the J2 coefficient (unnormalised).", EARTH_J2, **PLAUSIBLE["j2"].bounds()),
    F("earth_rotation_radps", "float", "Earth's rotation rate.", EARTH_ROTATION_RADPS,
      **PLAUSIBLE["earth_rotation_radps"].bounds()),
    F("flattening", "float", "Ellipsoid flattening (earth_shape = 'ellipsoid').", EARTH_FLATTENING,
      ge=0, lt=0.1),
    F("atmosphere", "str", "Density model: exponential, vallado (piecewise exponential table) or nrlmsis.",
      "vallado", choices=("exponential", "vallado", "nrlmsis")),
    F("rho0_kgpm3", "float", "Density at the base altitude h0 (within a factor 100 of Vallado's table 8-4 there).",
      REQUIRED, gt=0, when=_EXP),
    F("h0_km", "float", "Base altitude of the exponential model.", REQUIRED, when=_EXP,
      **PLAUSIBLE["atmosphere_h0_m"].bounds(KM)),
    F("scale_height_km", "float", "Scale height H of the exponential model.", REQUIRED, when=_EXP,
      **PLAUSIBLE["scale_height_m"].bounds(KM)),
    F("solar_activity", "str", "Solar and geomagnetic input of NRLMSIS: constant values, a table file or a "
      "model solar cycle.", "constant", choices=("constant", "table", "cycle"), when=_MSIS),
    F("f107_sfu", "float", "Daily F10.7 solar flux.", 150.0, gt=0, le=1000,
      when=_MSIS + (("solar_activity", ("constant",)),)),
    F("f107a_sfu", "float", "81-day mean F10.7 solar flux.", 150.0, gt=0, le=1000,
      when=_MSIS + (("solar_activity", ("constant",)),)),
    F("ap", "float", "Daily geomagnetic Ap index.", 15.0, ge=0, le=400,
      when=_MSIS + (("solar_activity", ("constant", "cycle")),)),
    F("solar_activity_file", "path", "Table of F10.7, F10.7a and Ap by date (relative to the scenario).",
      REQUIRED, when=_MSIS + (("solar_activity", ("table",)),)),
    F("f107_min_sfu", "float", "F10.7 at solar minimum.", 70.0, gt=0, le=1000,
      when=_MSIS + (("solar_activity", ("cycle",)),)),
    F("f107_max_sfu", "float", "F10.7 at solar maximum.", 180.0, gt=0, le=1000,
      when=_MSIS + (("solar_activity", ("cycle",)),)),
    F("cycle_min_epoch_utc", "epoch", "Epoch of a solar minimum.", "2019-12-01T00:00:00Z",
      when=_MSIS + (("solar_activity", ("cycle",)),)),
    F("cycle_period_days", "float", "Length of the solar cycle (at least two 81-day F10.7A windows).",
      11.0 * 365.25, ge=2 * 81,
      when=_MSIS + (("solar_activity", ("cycle",)),)),
    F("third_body", "strs", "Third bodies whose point-mass gravity acts (analytic VSOP2013/ELP2000 "
      "ephemerides, sim.forces.third_body): any of \"sun\", \"moon\".", (), choices=("sun", "moon")),
    F("srp", "bool", "Solar radiation pressure on (cannonball: cr and srp_area_m2 of each spacecraft, conical "
      "Earth shadow, sim.forces.srp).", False),
), checks=(zonals_need_j2, cycle_range, exponential_density))


def _bias_fields(default, tail: str = "") -> tuple[Field, ...]:
    """The injection-bias keys: in [spacecraft] (inherited by [[shells]] and [[satellites]]) and [[plane_biases]].

    Every satellite's flown mean elements get the bias on top of its seeded injection error; ``tail`` ends each doc.
    """
    return (
        F("injection_bias_a_m", "float", "Common injection offset (launch-batch bias) of the mean semi-major "
          f"axis{tail}, added to the flown elements on top of the seeded error (the nominal slots stay nominal).",
          default, ge=-1e6, le=1e6),
        F("injection_bias_i_deg", "float", f"Common injection offset of the mean inclination{tail}.", default,
          ge=-180, le=180),
        F("injection_bias_raan_deg", "float", f"Common injection offset of the mean right ascension of the node{tail}.",
          default, ge=-360, le=360),
        F("injection_bias_phase_deg", "float", "Common injection offset of the mean argument of latitude, the phase "
          f"along the orbit{tail}.", default, ge=-360, le=360),
        F("injection_bias_e", "float", "Magnitude of the common injection offset of the mean eccentricity "
          f"vector{tail}: (ex, ey) += injection_bias_e (cos w, sin w).", default, ge=0, lt=1),
        F("injection_bias_e_angle_deg", "float", f"Direction w of that offset{tail}: the argument of perigee of the "
          "offset vector, from the ascending node.", default, ge=-360, le=360),
    )


SPACECRAFT = Section("spacecraft", "Defaults for every satellite (each may be overridden per shell or "
                     "satellite; the injection biases also per plane, in [[plane_biases]]).", (
    F("mass_kg", "float", "Wet mass at the epoch (dry mass + propellant).", REQUIRED,
      **PLAUSIBLE["mass_kg"].bounds()),
    F("drag_area_m2", "float", "Cross-section area facing the flow.", REQUIRED, **PLAUSIBLE["area_m2"].bounds()),
    F("cd", "float", "Drag coefficient C_D.", 2.2, gt=0, le=10),
    F("cr", "float", "Radiation-pressure coefficient C_R of the cannonball model (1: absorbing, 2: mirror).",
      DEFAULT_CR, gt=0, le=3),
    F("srp_area_m2", "float", "Cross-section area facing the Sun (default: drag_area_m2).", None,
      **PLAUSIBLE["area_m2"].bounds()),
    F("isp_s", "float", "Specific impulse of the thruster.", 220.0, gt=0, **PLAUSIBLE["isp_s"].bounds()),
    F("propellant_kg", "float", "Propellant on board at the epoch (part of mass_kg).", REQUIRED, ge=0),
    F("thrust_n", "float", "Thrust for finite burns (absent: impulsive burns).", None, gt=0,
      **PLAUSIBLE["thrust_n"].bounds()),
    F("ballistic_spread_frac", "float", "Half-width of the seeded uniform spread of C_D A / m per satellite.",
      0.0, ge=0, lt=1),
    F("injection_sigma_a_m", "float", "Seeded Gaussian injection error, semi-major axis (1 sigma).", 0.0, ge=0),
    F("injection_sigma_u_deg", "float", "Injection error, argument of latitude (1 sigma).", 0.0, ge=0, le=180),
    F("injection_sigma_i_deg", "float", "Injection error, inclination (1 sigma); an error that takes i past 0 or "
      "180 deg is folded back (the same plane seen from its other node: the node and the argument of latitude turn "
      "by 180 deg), so equatorial orbits take it whatever the seed.", 0.0, ge=0, le=180),
    F("injection_sigma_raan_deg", "float", "Injection error, right ascension of the node (1 sigma).", 0.0,
      ge=0, le=180),
    F("injection_sigma_e", "float", "Injection error, eccentricity vector components (1 sigma).", 0.0,
      ge=0, lt=1),
) + _bias_fields(0.0), required=True,
    checks=(propellant_below_mass, thrust_acceleration))

SHELLS = Section("shells", "Generated constellations: Walker delta/star i:T/P/F shells, sun-synchronous "
                 "shells.", (
    F("kind", "str", "Pattern of the shell.", REQUIRED,
      choices=("walker-delta", "walker-star", "sun-synchronous")),
    F("altitude_km", "float", "Altitude of the circular orbits above re_m.", REQUIRED,
      **PLAUSIBLE["altitude_m"].bounds(KM)),
    F("inclination_deg", "float", "Inclination of every plane (0 and 180: equatorial).", REQUIRED, ge=0, le=180,
      when=_WALKER),
    F("ltan_h", "float", "Local time of the ascending node.", REQUIRED, ge=0, lt=24, when=_SSO),
    F("total", "int", f"Number of satellites T (the whole fleet, shells, satellites and imports together, is at "
      f"most {MAX_FLEET_SATELLITES:,}).", REQUIRED, ge=1),
    F("planes", "int", "Number of orbital planes P.", REQUIRED, ge=1, when=_WALKER),
    F("planes", "int", "Number of orbital planes P.", 1, ge=1, when=_SSO),
    F("phasing", "int", "Walker phasing F, in 0..P-1.", 0, ge=0, when=_WALKER),
    F("raan0_deg", "float", "Right ascension of the node of the first plane.", 0.0, ge=-360, le=360,
      when=_WALKER),
    F("alpha0_deg", "float", "Mean argument of latitude of the first slot of the first plane.", 0.0,
      ge=-360, le=360, when=_WALKER),
    F("id_prefix", "str", "Prefix of the generated satellite ids (default: from the shell's index)."),
), array=True, inherit="spacecraft", checks=(walker_geometry, nonempty_id("id_prefix"),
                                            at_most(("total", MAX_FLEET_SATELLITES, 1, "")), shell_bias))

PLANE_BIASES = Section("plane_biases", "Injection biases of one plane (or one slot) of a shell, a plane placed by its "
                       "own launch: each key given replaces the shell's value there, a slot's entry its plane's.", (
    F("shell", "int", "The shell, counted from 1 in the order of the [[shells]] tables.", 1, ge=1),
    F("plane", "int", "The plane of that shell, counted from 1 (the P number of the satellite ids).", REQUIRED,
      ge=1),
    F("slot", "int", "Only this slot of the plane, counted from 1 (the S number of the ids; absent: the whole "
      "plane).", None, ge=1),
) + _bias_fields(None, " (absent: the shell's)"), array=True, checks=(plane_bias,))

SATELLITES = Section("satellites", "Explicit satellites in Keplerian, nonsingular or Cartesian elements (counted in "
                     f"the fleet's {MAX_FLEET_SATELLITES:,} at most, with the shells and the imports).", (
    F("id", "str", "Satellite id, unique in the scenario.", REQUIRED),
    F("elements", "str", "Whether the elements are mean (J2-averaged) or osculating.", "osculating",
      choices=("mean", "osculating")),
    F("element_set", "str", "Form of the elements (inferred from the keys given when absent).", REQUIRED,
      choices=("keplerian", "nonsingular", "cartesian")),
    F("a_km", "float", f"Semi-major axis (or give altitude_km); a - re_m at most {MAX_ALTITUDE_M / KM:,g} km.", None,
      gt=0, when=_KEP_NS),
    F("altitude_km", "float", "a - re_m, instead of a_km.", None, when=_KEP_NS, **PLAUSIBLE["altitude_m"].bounds(KM)),
    F("e", "float", "Eccentricity.", REQUIRED, ge=0, lt=1, when=_KEP),
    F("ex", "float", "Eccentricity vector e cos(argp).", REQUIRED, gt=-1, lt=1, when=_NS),
    F("ey", "float", "Eccentricity vector e sin(argp).", REQUIRED, gt=-1, lt=1, when=_NS),
    F("i_deg", "float", "Inclination.", REQUIRED, ge=0, le=180, when=_KEP_NS),
    F("raan_deg", "float", "Right ascension of the ascending node.", REQUIRED, when=_KEP_NS),
    F("argp_deg", "float", "Argument of perigee.", REQUIRED, when=_KEP),
    F("mean_anomaly_deg", "float", "Mean anomaly (or give true_anomaly_deg).", None, when=_KEP),
    F("true_anomaly_deg", "float", "True anomaly, instead of mean_anomaly_deg.", None, when=_KEP),
    F("u_deg", "float", "Argument of latitude argp + true anomaly.", REQUIRED, when=_NS),
    F("r_eci_km", "floats", "Position in the inertial frame.", REQUIRED, length=3, when=_CART),
    F("v_eci_mps", "floats", "Velocity in the inertial frame.", REQUIRED, length=3, when=_CART),
), array=True, inherit="spacecraft",
    one_of=((("a_km", "altitude_km"), True), (("mean_anomaly_deg", "true_anomaly_deg"), True)),
    checks=(nonempty_id("id"), satellite_orbit, near_circular, cartesian_osculating, satellite_bias),
    prepare=infer_element_set,
    finish=satellite_finish)

IMPORTS = Section("imports", "Satellites read from a TLE/3LE, CCSDS OMM or OEM file (Cartesian states at the "
                  f"epoch, see sim.io.imports; counted in the fleet's {MAX_FLEET_SATELLITES:,} at most).", (
    F("file", "path", "TLE/3LE, OMM (KVN or XML) or OEM file (relative to the scenario).", REQUIRED),
    F("format", "str", "Format of the file (default: from its first keyword).", None, choices=("tle", "omm", "oem")),
    F("epoch_utc", "epoch", "Epoch at which the states are taken (default: the scenario epoch); a different "
      "epoch is a relabelling: that state starts the run at the scenario epoch."),
    F("objects", "strs", "Names or catalogue numbers/object ids to import (default: every object)."),
    F("id_prefix", "str", "Prefix of the satellite ids (id = prefix-name; default: the object names)."),
), array=True, inherit="spacecraft", checks=(nonempty_id("id_prefix"),))

POLICY = Section("policy", "The keeping policy that runs, and the sub-tables [policy.<name>] of any number "
                 "of policies.", (
    F("kind", "str", "Policy that runs: a registered name, 'module:Class', or 'none' (free drift).", "none"),
    F("check_interval_s", "float", "Cadence of the policy checks (engine).", 86400.0, ge=1),
), open_tables=True, checks=(policy_kind,))

#: Products a run always writes (its record, read by --resume, compare and export): not listed in ``formats``.
ALWAYS_WRITTEN = ("parquet", "summary")


def extra_formats(v: dict, ctx: dict) -> list:
    """``formats`` lists only the extra products: the tables and summary.json are always written."""
    given = [f for f in v.get("formats") or () if f in ALWAYS_WRITTEN]
    if not given:
        return []
    return [("formats", f"{given[0]!r} is always written (the Parquet tables and summary.json are the run's "
                        "record): list only the extra products, 'rerun' or 'oem', or none")]


OUTPUT = Section("output", "What is recorded: the samples' step and the extra products of the run.", (
    F("sample_step_s", "float", "Step of the sampled state tables.", 3600.0, ge=1),
    F("formats", "strs", "Extra products, besides the Parquet tables and summary.json (always written): "
      "'rerun', the recording DIR/<name>.rrd (as --rrd, which wins); 'oem', CCSDS OEM files per satellite in "
      "DIR/oem/ (as keepsim export DIR --oem DIR/oem), written when the run finishes.", (),
      choices=("rerun", "oem") + ALWAYS_WRITTEN),
), checks=(extra_formats,), removed=(("record_mean_elements", "removed: mean elements are always recorded "
                                      "(samples.parquet columns mean_a_m ... mean_alpha_rad); delete this key"),))

EXECUTION_ERRORS = Section("execution_errors", "Seeded errors of every executed burn.", (
    F("magnitude_sigma_frac", "float", "Relative 1-sigma error of the burn magnitude.", 0.0, ge=0, lt=1),
    F("pointing_sigma_deg", "float", "1-sigma pointing error of the burn direction.", 0.0, ge=0, le=180),
))

NAVIGATION = Section("navigation", "Seeded noise on the state the policy sees.", (
    F("position_sigma_m", "float", "1-sigma position noise per axis.", 0.0, ge=0),
    F("velocity_sigma_mps", "float", "1-sigma velocity noise per axis.", 0.0, ge=0),
))

_OUTAGE = (("kind", ("thruster_outage",)),)
_MISSED = (("kind", ("missed_manoeuvre",)),)
FAULTS = Section("faults", "Injected faults.", (
    F("kind", "str", "Fault type.", REQUIRED,
      choices=("thruster_outage", "missed_manoeuvre", "magnitude_error", "pointing_error")),
    F("sat_id", "str", "Satellite affected.", REQUIRED),
    F("start_days", "float", "Start of the outage after the epoch.", REQUIRED, ge=0, when=_OUTAGE),
    F("end_days", "float", "End of the outage after the epoch.", REQUIRED, ge=0, when=_OUTAGE),
    F("t_days", "float", "Time after the epoch of the one manoeuvre missed (or give probability).", None,
      ge=0, when=_MISSED),
    F("probability", "float", "Probability that each manoeuvre is missed.", None, ge=0, le=1, when=_MISSED),
    F("value_frac", "float", "Relative magnitude error of every burn (0.1: 10 % too large).", REQUIRED,
      gt=-1, le=10, when=(("kind", ("magnitude_error",)),)),
    F("value_deg", "float", "Pointing error of every burn.", REQUIRED, ge=0, le=180,
      when=(("kind", ("pointing_error",)),)),
), array=True, one_of=((("t_days", "probability"), True),),
    checks=(outage_order, nonempty_id("sat_id")))

REENTRY = Section("reentry", "When a satellite counts as re-entered.", (
    F("altitude_floor_km", "float", "Altitude below which a satellite is re-entered.", 120.0, gt=0, lt=1000),
))

SCREENING = Section("screening", "Conjunction screening and collision probability.", (
    F("enabled", "bool", "Run the screening.", False),
    F("step_s", "float", "Time step of the coarse screening.", 60.0, ge=1.0),
    F("volume_rtn_km", "floats", "Radial, along-track, cross-track semi-axes of the screening ellipsoid (in the "
      "primary's RTN frame).", (0.5, 17.0, 20.0), gt=0, length=3),
    F("sphere_radius_km", "float", "Radius of a spherical screening volume, instead of the ellipsoid.", None,
      gt=0),
    F("pc_threshold", "float", "Collision probability above which an avoidance is planned.", 1e-4,
      gt=0, le=1),
    F("hbr_m", "float", "Combined hard-body radius.", 5.0, gt=0),
    F("sigma_rtn_m", "floats", "1-sigma position uncertainty, radial, along-track, cross-track.",
      (100.0, 300.0, 100.0), ge=0, length=3),
    F("catalog_file", "path", "TLE catalogue of other objects (relative to the scenario)."),
    F("horizon_days", "float", "Look-ahead of each screening.", 7.0, gt=0),
    F("interval_days", "float", "Cadence of the screening during a run.", 1.0, ge=0.001),
    F("miss_limit_m", "float", "Miss distance below which an encounter needs avoidance whatever its Pc.", None,
      gt=0),
    F("sigma_growth_rtn_mps", "floats", "Growth rate of each 1-sigma position uncertainty with prediction time.",
      (0.0, 0.0, 0.0), ge=0, length=3),
    F("catalog_sigma_rtn_m", "floats", "1-sigma position uncertainty of catalogue objects (default: "
      "sigma_rtn_m).", None, ge=0, length=3),
    F("avoidance", "bool", "Plan avoidance manoeuvres for encounters above threshold.", True),
    F("screen_plans", "bool", "Screen every keeping plan before it is committed (shift or defer it if it "
      "would create an encounter above threshold).", True),
    F("avoidance_lead_orbits", "float", "Latest avoidance burn, in orbits before the TCA.", 0.5, ge=0, le=20),
    F("avoidance_window_orbits", "float", "Span of candidate avoidance burn times before the latest one.", 2.0,
      gt=0, le=50),
    F("max_avoidance_dv_mps", "float", "Largest avoidance impulse per burn and component.", 1.0, gt=0),
), one_of=((("volume_rtn_km", "sphere_radius_km"), False),), finish=sphere_replaces_box)

FORMATION = Section("formation", "A chief/deputy formation and its relative-orbit targets.", (
    F("chief", "str", "Id of the chief satellite.", REQUIRED),
    F("deputy", "str", "Id of the deputy satellite.", REQUIRED),
    F("a_de_m", "float", "Target relative eccentricity vector magnitude times a.", 0.0, ge=0),
    F("a_di_m", "float", "Target relative inclination vector magnitude times a.", 0.0, ge=0),
    F("phase_deg", "float", "Angle between the relative e and i vectors (0: parallel, safe helix).", 0.0),
    F("along_track_m", "float", "Target mean along-track separation.", 0.0),
    F("min_rn_separation_m", "float", "Smallest radial/normal separation allowed.", 0.0, ge=0),
), checks=(distinct_chief_deputy,))

#: Every section, in processing order (later sections may read earlier ones through ``ctx``).
SECTIONS: tuple[Section, ...] = (SCENARIO, FORCE_MODEL, SPACECRAFT, SHELLS, PLANE_BIASES, SATELLITES, IMPORTS, POLICY,
                                 OUTPUT, EXECUTION_ERRORS, NAVIGATION, FAULTS, REENTRY, SCREENING, FORMATION)
SECTION_BY_NAME = {s.name: s for s in SECTIONS}


def _literal(x) -> str:
    """A default as it would be written in TOML (``true``, ``"sphere"``, ``[0.5, 17.0, 20.0]``)."""
    if x is None:
        return ""
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, (tuple, list)):
        return "[" + ", ".join(_literal(e) for e in x) + "]"
    return f'"{x}"' if isinstance(x, str) else repr(x)


def describe_markdown() -> str:
    """The reference of the format as Markdown: one table per section (key, type, unit, range, default, doc)."""
    out = []
    for s in SECTIONS:
        out += [f"### `{'[[' + s.name + ']]' if s.array else '[' + s.name + ']'}`", "", s.doc, "",
                "| key | type | unit | range | default | description |", "|---|---|---|---|---|---|"]
        for f in s.fields:
            twin = f" / `{f.si_key}`" if f.si_key != f.key else ""
            default = "required" if f.default is REQUIRED else _literal(f.default)
            cond = " Only when " + " and ".join(f"{k} = {' or '.join(map(repr, vs))}" for k, vs in f.when)
            doc = f.doc + (cond + "." if f.when else "")
            out.append(f"| `{f.key}`{twin} | {f.kind} | {f.unit.label} | {f.interval()} | {default} | {doc} |")
        if s.inherit:
            out.append(f"\nEvery `[{s.inherit}]` key may be overridden here.")
        out.append("")
    return "\n".join(out)
