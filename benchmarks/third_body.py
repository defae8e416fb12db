"""Third-body and SRP benchmark: ephemeris truncation thresholds, cost of each force, the smoothed shadow.

    python benchmarks/third_body.py                      # all parts
    python benchmarks/third_body.py --part thresholds    # the table behind VSOP_THRESHOLD / ELP_THRESHOLD
    python benchmarks/third_body.py --part slowdown --sats 10000 --days 1
    python benchmarks/third_body.py --part shadow

1. ``thresholds``: a 700 km sun-synchronous orbit (LTAN 10:30 at the epoch, mean inclination from
   :func:`constellations.sso.sun_synchronous_inclination_rad`, RAAN from :func:`raan_for_ltan_rad`; four
   satellites 90 deg apart in one SIMD batch) propagated for ``--years`` under J2 + Sun + Moon, no drag,
   with the VSOP2013/ELP2000 series truncated at each threshold (ELP at the finest VSOP, VSOP at the finest
   ELP). Daily states are converted to mean
   elements (:func:`sim.kernels.mean_elements.cartesian_to_mean`) and the mean-inclination drift is the slope of a
   least-squares line (deg/yr; the difference of the first and last day is printed beside it). Cost:
   satellite-days per CPU second of the batch over 120 days, best of ``--repeat`` interleaved rounds
   (compiled code warmed up first), measured for each series with its body alone and added for the pairs;
   ``day-7 |dr|`` is the largest position difference from the finest pair after 7 days. The verdict picks,
   for each series, the cheapest threshold whose drift is within 0.5 % of the finest one's.
2. ``slowdown``: throughput of the ``benchmarks/propagation.py`` fleet (400-1200 km, J2 + exponential
   drag, ``--sats`` x ``--days``, the default tolerance of that span) with each force added, as ratios
   of the J2 + drag CPU time (best of ``--repeat``).
3. ``shadow``: the smoothed conical shadow against the piecewise one on a 700 km orbit with the Sun in
   its plane: the SRP impulse over one orbit, the time spent in the transitions, and the integrator's
   steps per orbit with SRP off and on.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.core.constants import EarthModel  # noqa: E402
from sim.forces import third_body as tb  # noqa: E402

EPOCH = np.datetime64("2026-01-01T00:00:00", "ns")
YEAR_S = 365.25 * 86400.0
ELP_LEVELS = (1e-3, 1e-4, 1e-5)
VSOP_LEVELS = (1e-4, 1e-5, 1e-6)
#: Span of the cost measurement, days.
COST_DAYS = 120.0
#: A threshold is good enough when its inclination drift is within this fraction of the finest one's.
DRIFT_MATCH = 0.005


def _sso_states(earth: EarthModel, n: int = 4) -> np.ndarray:
    from constellations.sso import sun_synchronous_inclination_rad
    from sim.kernels.mean_elements import mean_to_cartesian
    from sim.kernels.sun import raan_for_ltan_rad

    a = earth.re_m + 700e3
    inc = float(sun_synchronous_inclination_rad(a, 0.0, earth))
    raan = float(raan_for_ltan_rad(10.5, EPOCH))
    mean = np.array([[a, 0.0, 0.0, inc, raan, 0.5 * np.pi * k] for k in range(n)])
    return mean_to_cartesian(mean, earth)


def _force(earth, bodies, vsop: float, elp: float):
    """Force model with the series truncated at (vsop, elp): the thresholds are read when the expressions are
    built, and are part of the integrator cache's key, so set them before every call."""
    from sim.propagation.fleet import ForceModel

    tb.VSOP_THRESHOLD, tb.ELP_THRESHOLD = vsop, elp
    return ForceModel(earth, None, third_body=bodies, epoch=EPOCH)


def _drift(earth, s0, years: float, bodies, vsop: float, elp: float):
    """(mean-inclination slope deg/yr, first-to-last change deg, day-7 positions (n, 3) m, size of the Taylor
    decomposition) for one threshold pair."""
    from sim.kernels.mean_elements import cartesian_to_mean
    from sim.propagation.fleet import propagate_states
    from sim.propagation.numerical import integrator

    force = _force(earth, bodies, vsop, elp)
    days = int(round(years * 365.25))
    t = np.arange(days + 1) * 86400.0
    n = s0.shape[0]
    traj = propagate_states(force, s0, t)
    size = len(integrator(force.dynamics(), force.tol, 4).decomposition)  # the work per step grows with it
    mean = cartesian_to_mean(traj.state_eci.reshape(-1, 6), earth).reshape(n, t.size, 6)
    inc_deg = np.degrees(mean[:, :, 3]).mean(axis=0)  # the four phases' mean
    slope = np.polyfit(t / YEAR_S, inc_deg, 1)[0]
    return slope, inc_deg[-1] - inc_deg[0], traj.state_eci[:, min(7, days), :3], size


def _speeds(earth, s0, configs, repeat: int) -> list[float]:
    """Satellite-days per CPU second of each ``(bodies, vsop, elp)`` over COST_DAYS: the best of ``repeat``
    rounds, the configurations taking turns within a round (the machine is shared: CPU time, the best round
    and the interleaving keep other jobs and slow drifts of the clock out of the comparison)."""
    from sim.propagation.fleet import propagate_states

    span = np.array([0.0, COST_DAYS * 86400.0])
    best = [np.inf] * len(configs)
    for cfg in configs:
        propagate_states(_force(earth, *cfg), s0, span / COST_DAYS)  # compile outside the timing
    for _ in range(repeat):
        for k, cfg in enumerate(configs):
            force = _force(earth, *cfg)
            t0 = time.process_time()
            propagate_states(force, s0, span)
            best[k] = min(best[k], time.process_time() - t0)
    return [s0.shape[0] * COST_DAYS / b for b in best]


def _pick(rows, finest) -> float:
    """The cheapest row whose slope is within DRIFT_MATCH of ``finest``'s (rows: (label, slope, speed))."""
    return max((r for r in rows if abs(r[1] / finest[1] - 1) <= DRIFT_MATCH), key=lambda r: r[2])[0]


def thresholds(args) -> None:
    earth = EarthModel()
    s0 = _sso_states(earth)
    saved = tb.VSOP_THRESHOLD, tb.ELP_THRESHOLD
    pairs = [(VSOP_LEVELS[-1], e) for e in ELP_LEVELS] + [(v, ELP_LEVELS[-1]) for v in VSOP_LEVELS[:-1]]
    sun_moon = ("sun", "moon")
    try:
        j2 = _drift(earth, s0, args.years, (), *saved)
        res = {p: _drift(earth, s0, args.years, sun_moon, *p) for p in pairs}
        # each series' cost with its body alone (the two add; timed with the other body on, the big ELP 1e-5
        # code would blur the VSOP differences)
        cost = [((), *saved)] + [(("sun",), v, ELP_LEVELS[0]) for v in VSOP_LEVELS] + [
            (("moon",), VSOP_LEVELS[0], e) for e in ELP_LEVELS]
        speeds = _speeds(earth, s0, cost, args.repeat)
    finally:
        tb.VSOP_THRESHOLD, tb.ELP_THRESHOLD = saved
    j2_speed = speeds[0]
    sun_speed = dict(zip(VSOP_LEVELS, speeds[1:1 + len(VSOP_LEVELS)], strict=True))
    moon_speed = dict(zip(ELP_LEVELS, speeds[1 + len(VSOP_LEVELS):], strict=True))
    speed = {(v, e): 1.0 / (1.0 / sun_speed[v] + 1.0 / moon_speed[e] - 1.0 / j2_speed) for v, e in pairs}
    finest = res[VSOP_LEVELS[-1], ELP_LEVELS[-1]]
    print(f"== ephemeris thresholds: 700 km SSO, LTAN 10:30, {args.years:g} yr, J2 + Sun + Moon, no drag, "
          f"4 satellites in one batch ==")
    print(f"J2 only: mean-inclination slope {j2[0]:+.6f} deg/yr, change {j2[1]:+.6f} deg, {j2_speed:8.0f} "
          f"sat-days/s, decomposition {j2[3]}")
    print(f"{'VSOP':>7} {'ELP':>7} {'slope deg/yr':>13} {'change deg':>11} {'vs finest':>10} {'day-7 |dr| m':>13} "
          f"{'sat-days/s':>11} {'decomposition':>14}")
    for (vsop, elp), (slope, change, r7, size) in res.items():
        dr = np.linalg.norm(r7 - finest[2], axis=1).max()
        print(f"{vsop:7.0e} {elp:7.0e} {slope:+13.6f} {change:+11.6f} {100 * (slope / finest[0] - 1):+9.3f}% "
              f"{dr:13.1f} {speed[vsop, elp]:11.0f} {size:14d}")
    sun_costs = ", ".join(f"VSOP {v:g}: {sun_speed[v]:.0f}" for v in VSOP_LEVELS)
    moon_costs = ", ".join(f"ELP {e:g}: {moon_speed[e]:.0f}" for e in ELP_LEVELS)
    print(f"cost of each series alone (sat-days/s): Sun {sun_costs}; Moon {moon_costs} (the column above adds them)")
    elp_rows = [(e, res[VSOP_LEVELS[-1], e][0], moon_speed[e]) for e in ELP_LEVELS]
    vsop_rows = [(v, res[v, ELP_LEVELS[-1]][0], sun_speed[v]) for v in VSOP_LEVELS]
    pick = _pick(vsop_rows, vsop_rows[-1]), _pick(elp_rows, elp_rows[-1])
    print(f"cheapest within {100 * DRIFT_MATCH:g} % of the finest: VSOP {pick[0]:g}, ELP {pick[1]:g} "
          f"(finest: VSOP {VSOP_LEVELS[-1]:g}, ELP {ELP_LEVELS[-1]:g})")
    try:
        slope, change, r7, size = _drift(earth, s0, args.years, sun_moon, *pick)
        j2_speed, pair_speed, finest_speed = _speeds(
            earth, s0, [((), *saved), (sun_moon, *pick), (sun_moon, VSOP_LEVELS[-1], ELP_LEVELS[-1])], args.repeat)
    finally:
        tb.VSOP_THRESHOLD, tb.ELP_THRESHOLD = saved
    print(f"the pair: slope {slope:+.6f} deg/yr ({100 * (slope / finest[0] - 1):+.3f} %), day-7 |dr| "
          f"{np.linalg.norm(r7 - finest[2], axis=1).max():.1f} m, decomposition {size}; timed against J2 only and "
          f"the finest pair: {pair_speed:.0f}, {j2_speed:.0f} and {finest_speed:.0f} sat-days/s "
          f"({j2_speed / pair_speed:.1f}x the J2-only cost, {pair_speed / finest_speed:.1f}x faster than the finest)")


def _fleet(n: int, days: float):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from propagation import make_input

    from sim.io.propagate_input import parse_propagate_input

    return parse_propagate_input(make_input(n, days, 3600.0), "bench")


def slowdown(args) -> None:
    from sim.forces.atmosphere import ExponentialAtmosphere
    from sim.propagation.fleet import ForceModel, propagate_states

    job = _fleet(args.sats, args.days)
    atm = ExponentialAtmosphere(3.614e-13, 700e3, 88667.0)
    t_out = job.output_times_s()
    cr_area = 1.3 * 1.0  # C_R 1.3 on the 1 m^2 of the benchmark's spacecraft (100 kg)
    cases = [("J2 + drag", (), False), ("+ Sun", ("sun",), False), ("+ Moon", ("moon",), False),
             ("+ Sun + Moon", ("sun", "moon"), False), ("+ SRP", (), True),
             ("+ Sun + Moon + SRP", ("sun", "moon"), True)]
    print(f"== cost of each force: {args.sats} satellites x {args.days:g} day(s), 400-1200 km, tol {job.tol:g}, "
          f"one core, CPU time, best of {args.repeat} interleaved rounds ==")
    forces = [ForceModel(job.earth, atm, tol=job.tol, third_body=bodies, srp=srp, epoch=EPOCH)
              for _, bodies, srp in cases]
    for force in forces:  # compile outside the timing
        propagate_states(force, job.state_eci[:8], t_out[:2], job.mass_kg[:8], job.cd_area_m2[:8], cr_area_m2=cr_area)
    best = [np.inf] * len(cases)
    for _ in range(args.repeat):
        for k, force in enumerate(forces):
            t0 = time.process_time()
            propagate_states(force, job.state_eci, t_out, job.mass_kg, job.cd_area_m2, cr_area_m2=cr_area)
            best[k] = min(best[k], time.process_time() - t0)
    for (name, _, _), t in zip(cases, best, strict=True):
        print(f"{name:<20} {t:8.2f} s  {args.sats * args.days / t:9.0f} sat-days/s  x{t / best[0]:6.2f}")


def shadow(args) -> None:
    from sim.forces import srp
    from sim.propagation.dynamics import Dynamics
    from sim.propagation.fleet import ForceModel, pack_ephemeris_pars
    from sim.propagation.numerical import integrator

    earth = EarthModel()
    a = earth.re_m + 700e3
    n_mot = np.sqrt(earth.mu_m3ps2 / a**3)
    period = 2 * np.pi / n_mot
    sun = tb.position_m("sun", EPOCH, 0.0)
    s_hat = sun / np.linalg.norm(sun)
    p_hat = np.cross(s_hat, [0.0, 0.0, 1.0])
    p_hat /= np.linalg.norm(p_hat)  # the orbit plane holds the Sun direction (beta = 0)
    q_hat = s_hat
    t = np.linspace(0.0, period, 2_000_001)
    u = n_mot * t
    r = a * (np.cos(u)[:, None] * p_hat + np.sin(u)[:, None] * q_hat)
    smooth = srp.acceleration_mps2(r, sun, 0.01, earth.re_m)
    nu_s = srp.shadow_factor(r, sun, earth.re_m)
    nu_c = srp.conical_shadow_factor(r, sun, earth.re_m)
    d = r - sun
    dn = np.linalg.norm(d, axis=1, keepdims=True)
    sunlit = srp.P_SUN_NPM2 * (tb.AU_M / dn) ** 2 * 0.01 * d / dn
    exact = sunlit * nu_c[:, None]
    dt = t[1] - t[0]
    imp_s, imp_c = smooth.sum(axis=0) * dt, exact.sum(axis=0) * dt
    shade = (sunlit - exact).sum(axis=0) * dt
    print(f"== smoothed conical shadow: 700 km, Sun in the orbit plane, C_R A/m = 0.01 m^2/kg, width "
          f"{srp.SHADOW_WIDTH:.4f} x the Sun's apparent radius ==")
    diff = np.linalg.norm(imp_s - imp_c)
    print(f"SRP impulse per orbit: conical {np.linalg.norm(imp_c) * 1e3:.6f} mm/s; |smooth - conical| "
          f"{diff * 1e9:.3f} nm/s = {diff / np.linalg.norm(shade):.1e} of the impulse the shadow removes "
          f"({np.linalg.norm(shade) * 1e3:.6f} mm/s)")
    trans_c = np.count_nonzero((nu_c > 0.005) & (nu_c < 0.995)) * dt
    trans_s = np.count_nonzero((nu_s > 0.005) & (nu_s < 0.995)) * dt
    print(f"time with 0.5 % < nu < 99.5 % per orbit: conical {trans_c:.1f} s, smooth {trans_s:.1f} s "
          f"(two crossings); max |nu_smooth - nu_conical| {np.abs(nu_s - nu_c).max():.3f}")
    state = np.concatenate([a * p_hat, n_mot * a * q_hat])
    for on in (False, True):
        force = ForceModel(earth, None, srp=on, epoch=EPOCH)
        dyn = Dynamics(earth, drag=False, srp=on)
        ta = integrator(dyn, 1e-12, 1)
        ta.time = 0.0
        ta.state[:] = np.concatenate([state, [0.0] * (len(dyn.state_names) - 6)])  # + the shadow-edge monitor
        if on:
            ta.pars[:] = pack_ephemeris_pars(force, 0.0, 0.01)[0]
        res = ta.propagate_until(10 * period)
        print(f"J2 + SRP {'on ' if on else 'off'}: {res[3] / 10:.1f} integrator steps per orbit (tol 1e-12)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="all", choices=("all", "thresholds", "slowdown", "shadow"))
    ap.add_argument("--years", type=float, default=1.0)
    ap.add_argument("--sats", type=int, default=10000)
    ap.add_argument("--days", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if args.part in ("all", "shadow"):
        shadow(args)
    if args.part in ("all", "thresholds"):
        thresholds(args)
    if args.part in ("all", "slowdown"):
        slowdown(args)


if __name__ == "__main__":
    main()
