"""From a validated scenario to the objects of a run: fleet, force model, engine config, policy context.

Shells are built by :mod:`constellations.walker` (Walker delta/star) or as sun-synchronous planes
(:mod:`constellations.sso`); explicit satellites come in mean or osculating Keplerian, nonsingular or
Cartesian form. Nominal slots are kept as mean elements; the seeded ballistic-coefficient spread, the
common injection biases (launch batch, plane, slot) and the seeded injection errors are applied to the
flown satellites only, so keeping policies see them as deviations from their slots.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from constellations.sso import frozen_eccentricity, sun_synchronous_inclination_secular_rad
from constellations.walker import walker
from sim.core.constants import EarthModel
from sim.core.errors import ScenarioError
from sim.core.plausible import MIN_ALTITUDE_M
from sim.core.time import NS_PER_S as NS
from sim.engine import EngineConfig, Fault, Fleet
from sim.forces.atmosphere import atmosphere_from_settings
from sim.kernels.elements import (
    keplerian_to_nonsingular,
    mean_from_true,
    nonsingular_to_cartesian,
)
from sim.kernels.injection import BIAS_KEYS, bias_increments, satellite_biases
from sim.kernels.mean_elements import (
    MAX_ECCENTRICITY,
    cartesian_to_mean,
    mean_to_cartesian,
    true_to_mean_latitude_elements,
)
from sim.kernels.sun import raan_for_ltan_rad
from sim.propagation.fleet import ForceModel


@dataclass(frozen=True)
class RunSetup:
    """Everything a run is built from (plain objects; the engine and policy are made from these)."""

    fleet: Fleet
    force: ForceModel
    engine: EngineConfig
    spacecraft_thrust_n: np.ndarray
    initial_mass_kg: np.ndarray


def earth_model(scenario) -> EarthModel:
    fm = scenario.force_model
    base = fm.earth_model()
    return base.with_zonals(fm.zonals_max_degree) if fm.zonals_max_degree > 2 else base


def force_model(scenario) -> ForceModel:
    fm = scenario.force_model
    earth = earth_model(scenario)
    atm = atmosphere_from_settings(fm, scenario.epoch) if fm.drag else None
    return ForceModel(earth, atm, third_body=tuple(fm.third_body or ()), srp=bool(fm.srp), epoch=scenario.epoch)


def _shell_elements(shell, shell_index: int, n_shells: int, scenario, earth: EarthModel):
    """Nominal mean elements (n, 6), ids, plane and slot arrays of one shell."""

    a = earth.re_m + shell.altitude_m
    if shell.kind == "sun-synchronous":
        # the run's own secular theory: J2, J2^2, the zonals and the third bodies switched on
        inc = sun_synchronous_inclination_secular_rad(a, None, earth, third_body=scenario.force_model.third_body or (),
                                                      epoch=scenario.epoch, ltan_h=shell.ltan_s / 3600.0)
        raan0 = float(raan_for_ltan_rad(shell.ltan_s / 3600.0, scenario.epoch))
        planes = shell.planes or 1
        pattern = "delta"
        phasing = 0
    else:
        inc, raan0, planes, phasing = shell.inclination_rad, shell.raan0_rad or 0.0, shell.planes, shell.phasing
        pattern = "star" if shell.kind == "walker-star" else "delta"
    e_vec = (0.0, 0.0)
    if shell.kind == "sun-synchronous" and 3 in earth.zonals:
        e_vec = tuple(float(x) for x in frozen_eccentricity(a, inc, earth))
    c = walker(inc, shell.total, planes, phasing, shell.altitude_m, pattern=pattern, raan0_rad=raan0,
               alpha0_rad=shell.alpha0_rad or 0.0, e_vector=e_vec, earth=earth)
    prefix = shell.id_prefix if shell.id_prefix else (f"S{shell_index + 1}" if n_shells > 1 else "")
    ids = tuple(f"{prefix}-{i}" if prefix else i for i in c.ids)
    groups = np.array([f"{prefix or 'shell'}-P{p + 1}" for p in c.plane], dtype=object)
    return np.array(c.elements_mean), ids, groups, np.array(c.plane), np.array(c.slot)


def _explicit_state(sat, earth: EarthModel) -> tuple[np.ndarray, np.ndarray]:
    """(mean elements, inertial state) of an explicit satellite."""
    mu = earth.mu_m3ps2
    if sat.element_set == "cartesian":
        state = np.concatenate([sat.r_eci_m, sat.v_eci_mps])
        if sat.elements == "mean":
            raise ScenarioError([f"satellites: {sat.id}: Cartesian states are osculating; set elements = 'osculating'"])
        return cartesian_to_mean(state, earth), state
    a = sat.a_m if sat.a_m is not None else earth.re_m + sat.altitude_m
    if sat.element_set == "nonsingular":
        ns_u = np.array([a, sat.ex, sat.ey, sat.i_rad, sat.raan_rad, sat.u_rad])
    else:
        m = sat.mean_anomaly_rad
        if m is None:
            m = float(mean_from_true(sat.true_anomaly_rad, sat.e))
        ns_u = keplerian_to_nonsingular(np.array([a, sat.e, sat.i_rad, sat.raan_rad, sat.argp_rad, m]))
    ns_alpha = true_to_mean_latitude_elements(ns_u)
    if sat.elements == "mean":
        return ns_alpha, mean_to_cartesian(ns_alpha, earth)
    state = nonsingular_to_cartesian(ns_u, mu)
    return cartesian_to_mean(state, earth), state


def _fold_inclination(elements: np.ndarray) -> np.ndarray:
    """Mean nonsingular elements (n, 6) with an inclination below 0 or above pi brought back into [0, pi].

    A seeded inclination error can tilt an equatorial (i = 0) or retrograde equatorial (i = pi) orbit's normal past
    the pole of the equator. The plane of inclination ``-i`` (or ``2 pi - i``) is the plane of inclination ``i``
    (or ``2 pi - i``) seen from its other node: the node turns by pi, and so do the argument of latitude and the
    eccentricity vector, both measured from the node. The satellite's position and velocity are unchanged, so the
    outcome no longer depends on the seed.
    """
    out = np.array(elements, dtype=float)
    below, above = out[:, 3] < 0.0, out[:, 3] > np.pi
    out[below, 3] = -out[below, 3]
    out[above, 3] = 2.0 * np.pi - out[above, 3]
    turn = below | above
    out[turn, 1:3] = -out[turn, 1:3]
    out[turn, 4] = np.mod(out[turn, 4] + np.pi, 2.0 * np.pi)
    out[turn, 5] = np.mod(out[turn, 5] + np.pi, 2.0 * np.pi)
    return out


def _check_injection(nominal: np.ndarray, bias: np.ndarray, bias_from: np.ndarray, flown: np.ndarray,
                     sig: np.ndarray, ids, where, earth: EarthModel, source: str) -> None:
    """Refuse injection biases and seeded injection errors that leave the mean elements' domain.

    First the biased elements ``nominal + bias`` (:func:`sim.kernels.injection.bias_increments`): a bias that brings the
    perigee altitude ``a (1 - e) - Re`` below ``MIN_ALTITUDE_M`` (150 km), the eccentricity to the near-circular
    limit (``MAX_ECCENTRICITY``, 0.1) or the inclination outside [0, 180] deg is refused, naming the bias key of
    the table that set it (``bias_from``). Then the flown elements, with the seeded errors: a > Re, e < 0.1,
    naming the ``injection_sigma_*`` key (an inclination error past 0 or 180 deg is folded back by
    :func:`_fold_inclination`, whatever the seed). ``nominal``, ``flown``: (n, 6) mean nonsingular elements;
    ``bias``: (n, 6) in the columns of :data:`sim.kernels.injection.BIAS_KEYS`;
    ``sig``: (n, 5) sigmas (a, e, i, raan, u).
    """

    biased = nominal + bias_increments(bias)
    e0, e1 = np.hypot(nominal[:, 1], nominal[:, 2]), np.hypot(biased[:, 1], biased[:, 2])
    hp0_m = nominal[:, 0] * (1.0 - e0) - earth.re_m
    hp_a_m = biased[:, 0] * (1.0 - e0) - earth.re_m
    hp_m = biased[:, 0] * (1.0 - e1) - earth.re_m
    i1 = biased[:, 3]
    floor_km = MIN_ALTITUDE_M / 1e3
    a_low = (bias[:, 0] < 0) & (hp_a_m < MIN_ALTITUDE_M) & (hp_a_m < hp0_m)
    e_big = (bias[:, 1] > 0) & (e1 >= MAX_ECCENTRICITY) & (e1 > e0)
    e_low = (bias[:, 1] > 0) & ~a_low & (hp_m < MIN_ALTITUDE_M) & (hp_m < hp_a_m)
    i_out = (bias[:, 3] != 0) & ((i1 < 0) | (i1 > np.pi)) & (nominal[:, 3] >= 0) & (nominal[:, 3] <= np.pi)
    col = {si: c for c, (si, _) in enumerate(BIAS_KEYS)}
    tests = ((0, a_low, lambda k: f"a perigee altitude a (1 - e) - Re of {hp_a_m[k] / 1e3:.6g} km "
                                  f"(must be >= {floor_km:g} km)"),
             (1, e_big, lambda k: f"an eccentricity of {e1[k]:.6g} (keepsim's near-circular theory needs "
                                  f"e < {MAX_ECCENTRICITY:g})"),
             (1, e_low, lambda k: f"a perigee altitude a (1 - e) - Re of {hp_m[k] / 1e3:.6g} km "
                                  f"(must be >= {floor_km:g} km)"),
             (col["injection_bias_i_rad"], i_out, lambda k: f"an inclination of {np.degrees(i1[k]):.6g} deg "
                                                            "(must be in [0, 180] deg)"))
    for c, bad, what in tests:
        hit = np.flatnonzero(bad)
        if hit.size:
            k = int(hit[0])
            raise ScenarioError([f"{source}: {bias_from[k, c]}.{BIAS_KEYS[c][1]}: the injection bias gives {ids[k]!r} "
                                 f"{what(k)}; reduce it"])
    tests = (("injection_sigma_a_m", sig[:, 0] > 0, flown[:, 0] <= earth.re_m, "a semi-major axis below Re"),
             ("injection_sigma_e", sig[:, 1] > 0, np.hypot(flown[:, 1], flown[:, 2]) >= MAX_ECCENTRICITY,
              f"an eccentricity >= {MAX_ECCENTRICITY:g} (keepsim's near-circular theory)"))
    for key, active, bad, what in tests:
        hit = np.flatnonzero(active & bad)
        if hit.size:
            k = int(hit[0])
            raise ScenarioError([f"{source}: {where[k]}.{key}: the seeded injection error gives {ids[k]!r} {what}; "
                                 "reduce it (or move the orbit away from the limit)"])


def build_setup(scenario, duration_s: float | None = None, seed: int | None = None) -> RunSetup:
    """Assemble fleet, force model and engine configuration from a loaded scenario.

    The flown mean elements are the nominal slots plus the injection biases
    (:mod:`sim.kernels.injection`) plus the seeded
    injection errors; the fleet's ``nominal_mean`` keeps the slots.
    """
    earth = earth_model(scenario)
    seed = scenario.seed if seed is None else seed
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EED]))
    ids, nominal, groups, planes, slots, craft, where, shell_of = [], [], [], [], [], [], [], []
    for k, shell in enumerate(scenario.shells):
        el, sid, grp, pl, sl = _shell_elements(shell, k, len(scenario.shells), scenario, earth)
        ids += sid
        nominal.append(el)
        groups += list(grp)
        planes += list(pl)
        slots += list(sl)
        craft += [shell.spacecraft] * len(sid)
        where += [f"shells[{k}]"] * len(sid)
        shell_of += [k] * len(sid)
    explicit_states = {}  # position in the fleet -> the state as given
    for j, sat in enumerate(scenario.satellites):
        mean, state = _explicit_state(sat, earth)
        explicit_states[len(ids)] = state
        ids.append(sat.id)
        nominal.append(mean[None])
        groups.append(sat.id)
        planes.append(-1)
        slots.append(0)
        craft.append(sat.spacecraft)
        where.append(f"satellites[{j}]")
        shell_of.append(-1)
    if not ids:
        raise ScenarioError([f"{scenario.source_path}: scenario has no satellites (add [[shells]] or [[satellites]])"])
    if len(set(ids)) != len(ids):
        dup = min(i for i, count in Counter(ids).items() if count > 1)
        tables = [where[k] for k, i in enumerate(ids) if i == dup]
        sat = next((t for t in tables if t.startswith("satellites")), None)
        field = f"{sat}.id" if sat else f"{tables[-1]}.id_prefix"
        raise ScenarioError([f"{scenario.source_path}: {field}: duplicate satellite id {dup!r} (also made by "
                             f"{', '.join(t for t in tables if t != (sat or tables[-1]))}; set id_prefix on shells)"])
    nominal = np.concatenate(nominal, axis=0)
    n = len(ids)
    mass = np.array([c.mass_kg for c in craft], dtype=float)
    prop = np.array([c.propellant_kg for c in craft], dtype=float)
    area = np.array([c.drag_area_m2 for c in craft], dtype=float)
    cd = np.array([c.cd for c in craft], dtype=float)
    spread = np.array([c.ballistic_spread_frac for c in craft], dtype=float)
    cd_area = cd * area * (1.0 + spread * rng.uniform(-1.0, 1.0, n))
    cr_area = np.array([c.cr * (c.drag_area_m2 if c.srp_area_m2 is None else c.srp_area_m2) for c in craft],
                       dtype=float)
    isp = np.array([c.isp_s for c in craft], dtype=float)
    thrust = np.array([c.thrust_n if c.thrust_n is not None else np.nan for c in craft], dtype=float)
    # injection biases (common offsets: spacecraft < shell or satellite < plane < slot) and seeded injection errors
    # on the flown mean elements; the nominal slots stay nominal
    bias, bias_from = satellite_biases(craft, where, np.array(shell_of), np.array(planes), np.array(slots),
                                       scenario.plane_biases)
    offset = bias_increments(bias)
    flown = nominal + offset
    sig = np.array([[c.injection_sigma_a_m, c.injection_sigma_e, c.injection_sigma_i_rad, c.injection_sigma_raan_rad,
                     c.injection_sigma_u_rad] for c in craft])
    noise = rng.standard_normal((n, 6))
    flown[:, 0] += sig[:, 0] * noise[:, 0]
    flown[:, 1] += sig[:, 1] * noise[:, 1] / np.sqrt(2)
    flown[:, 2] += sig[:, 1] * noise[:, 2] / np.sqrt(2)
    flown[:, 3] += sig[:, 2] * noise[:, 3]
    flown[:, 4] += sig[:, 3] * noise[:, 4]
    flown[:, 5] += sig[:, 4] * noise[:, 5]
    flown = _fold_inclination(flown)
    _check_injection(nominal, bias, bias_from, flown, sig, ids, where, earth, scenario.source_path)
    states = mean_to_cartesian(flown, earth)
    for k, st in explicit_states.items():
        if not np.any(sig[k]) and not np.any(offset[k]):  # flown exactly as given
            states[k] = st
    if not np.all(np.isfinite(states)):
        k = int(np.flatnonzero(~np.all(np.isfinite(states), axis=1))[0])
        raise ScenarioError([f"{scenario.source_path}: {where[k]}: could not build the initial state of {ids[k]!r} "
                             "(non-finite Cartesian state)"])
    fleet = Fleet(ids=tuple(ids), state_eci=states, mass_kg=mass, dry_mass_kg=mass - prop, cd_area_m2=cd_area,
                  isp_s=isp, thrust_n=thrust, group=np.array(groups, dtype=object), slot=np.array(slots),
                  nominal_mean=nominal, cr_area_m2=cr_area)
    dur = scenario.duration_s if duration_s is None else duration_s
    faults = []
    for k, f in enumerate(scenario.faults):
        if f.sat_id not in fleet.index:
            raise ScenarioError([f"{scenario.source_path}: faults[{k}].sat_id: {f.sat_id!r} is not a satellite of the "
                                 f"run (ids: {', '.join(list(fleet.ids)[:5])}{', ...' if len(fleet) > 5 else ''})"])
        start = f.start_s if f.start_s is not None else (f.t_s if f.t_s is not None else 0.0)
        end = f.end_s if f.end_s is not None else 2**62 / NS
        value = f.value_frac if f.value_frac is not None else (f.value_rad if f.value_rad is not None else 0.0)
        faults.append(Fault(f.kind, f.sat_id, int(round(start * NS)), int(min(end * NS, 2**62)), float(value),
                            float(f.probability or 0.0)))
    ee, nav = scenario.execution_errors, scenario.navigation
    engine = EngineConfig(epoch=scenario.epoch, duration_ns=int(round(dur * NS)),
                          sample_step_ns=int(round(scenario.output.sample_step_s * NS)),
                          check_interval_ns=int(round(scenario.policy.check_interval_s * NS)),
                          reentry_floor_m=scenario.reentry.altitude_floor_m,
                          magnitude_sigma_frac=ee.magnitude_sigma_frac, pointing_sigma_rad=ee.pointing_sigma_rad,
                          nav_position_sigma_m=nav.position_sigma_m, nav_velocity_sigma_mps=nav.velocity_sigma_mps,
                          faults=tuple(faults), fidelity=scenario.force_model.fidelity)
    return RunSetup(fleet=fleet, force=force_model(scenario), engine=engine, spacecraft_thrust_n=thrust,
                    initial_mass_kg=mass.copy())

