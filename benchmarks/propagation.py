"""Propagation benchmark: throughput, accuracy, and the mean-element fast path.

    python benchmarks/propagation.py --sats 10000 --days 1

Prints, for J2 + exponential drag (Vallado 700 km band, 400-1200 km near-circular orbits):

1. satellite-days per second on one core for ``keepsim propagate`` as a whole process (start-up, JSON
   input, CSV output every ``--output-step-s``) and for the in-process call, beside a plain heyoka
   batch-mode integration of the same input (``benchmarks/heyoka_reference.py``) at ``--ref-tol``,
   as whole processes and in-process, with the ratios keepsim / heyoka (min of ``--repeat`` runs);
2. the default-accuracy position error against keepsim at tol 1e-15 on a subset, and against the
   reference heyoka run;
3. the mean-element propagator against the numerical one over ``--mean-years`` (mean-a decay and
   nodal drift of the numerical run converted to mean elements) and the speed ratio.

The cost of the Sun, the Moon and SRP on the same fleet (as ratios of this J2 + drag throughput) is
``benchmarks/third_body.py --part slowdown``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.core.constants import EarthModel  # noqa: E402
from sim.kernels.elements import keplerian_to_cartesian  # noqa: E402

ATM = {"model": "exponential", "rho0_kgpm3": 3.614e-13, "h0_m": 700000.0, "scale_height_m": 88667.0}


def make_input(n: int, days: float, step_s: float, seed: int = 1) -> dict:
    earth = EarthModel()
    rng = np.random.default_rng(seed)
    kep = np.stack([earth.re_m + rng.uniform(400e3, 1200e3, n), rng.uniform(0.0, 0.01, n),
                    np.deg2rad(rng.uniform(30.0, 100.0, n)), rng.uniform(0, 2 * np.pi, n),
                    rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n)], axis=1)
    states = keplerian_to_cartesian(kep, earth.mu_m3ps2)
    sats = [{"id": f"S{k:05d}", "r_eci_m": states[k, :3].tolist(), "v_eci_mps": states[k, 3:].tolist(),
             "mass_kg": 100.0, "drag_area_m2": 1.0, "cd": 2.2} for k in range(n)]
    return {"epoch_utc": "2024-01-01T00:00:00Z", "duration_s": days * 86400.0, "output_step_s": step_s,
            "force_model": {"mu_m3ps2": earth.mu_m3ps2, "re_m": earth.re_m, "j2": earth.j2,
                            "earth_rotation_radps": earth.rotation_radps, "earth_shape": "sphere",
                            "drag": {"atmosphere": ATM}},
            "satellites": sats}


def timed(cmd: list[str], repeat: int) -> tuple[float, str]:
    best, out = np.inf, ""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
        best = min(best, time.perf_counter() - t0)
        out = res.stdout
    return best, out


def in_process(data: dict, repeat: int, tol: float | None = None):
    from sim.forces.atmosphere import ExponentialAtmosphere
    from sim.io.propagate_input import parse_propagate_input
    from sim.propagation.fleet import ForceModel, propagate_states

    job = parse_propagate_input(data, "bench")
    force = ForceModel(job.earth, ExponentialAtmosphere(ATM["rho0_kgpm3"], ATM["h0_m"], ATM["scale_height_m"]),
                       tol=tol or job.tol)
    t_out = job.output_times_s()
    best, traj = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        traj = propagate_states(force, job.state_eci, t_out, job.mass_kg, job.cd_area_m2)
        best = min(best, time.perf_counter() - t0)
    return best, traj


def throughput(args) -> None:
    n, days = args.sats, args.days
    data = make_input(n, days, args.output_step_s)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "in.json"
        path.write_text(json.dumps(data))
        py = sys.executable
        # warm the compiled-code caches of both (heyoka caches JIT output on disk)
        subprocess.run([py, "-m", "sim.jobs.cli", "propagate", str(path), "--out", str(Path(tmp) / "w.csv")],
                       check=True, cwd=ROOT, capture_output=True)
        subprocess.run([py, str(ROOT / "benchmarks" / "heyoka_reference.py"), str(path), "--tol",
                        str(args.ref_tol)], check=True, capture_output=True)
        t_cli, _ = timed([py, "-m", "sim.jobs.cli", "propagate", str(path), "--out", str(Path(tmp) / "o.csv")],
                         args.repeat)
        t_ref, out = timed([py, str(ROOT / "benchmarks" / "heyoka_reference.py"), str(path), "--tol",
                            str(args.ref_tol), "--out-npy", str(Path(tmp) / "ref.npy")], args.repeat)
        ref_inproc = json.loads(out)["propagation_s"]
        t_in, traj = in_process(data, args.repeat)
        ref_states = np.load(Path(tmp) / "ref.npy")
    sd = n * days
    print(f"== throughput: {n} satellites x {days:g} day(s), J2 + exponential drag, one core ==")
    print(f"keepsim propagate (whole process, CSV every {args.output_step_s:g} s): {t_cli:7.3f} s "
          f"= {sd / t_cli:9.0f} sat-days/s")
    print(f"heyoka reference  (whole process, tol {args.ref_tol:g}, no output)   : {t_ref:7.3f} s "
          f"= {sd / t_ref:9.0f} sat-days/s   ratio keepsim/heyoka speed {t_ref / t_cli:.2f}")
    print(f"keepsim in-process propagate_states                       : {t_in:7.3f} s "
          f"= {sd / t_in:9.0f} sat-days/s")
    print(f"heyoka reference in-process                               : {ref_inproc:7.3f} s "
          f"= {sd / ref_inproc:9.0f} sat-days/s   ratio keepsim/heyoka speed {ref_inproc / t_in:.2f}")
    err = np.linalg.norm(traj.state_eci[:, -1, :3] - ref_states[:, :3], axis=1)
    print(f"final-position difference keepsim (default tol) vs reference (tol {args.ref_tol:g}): "
          f"max {err.max():.3f} m, median {np.median(err):.3f} m")


def accuracy(args) -> None:
    sub = make_input(min(args.sats, 64), args.days, args.output_step_s, seed=2)
    _, default = in_process(sub, 1)
    _, tight = in_process(sub, 1, tol=1e-15)
    err = np.linalg.norm(default.state_eci[..., :3] - tight.state_eci[..., :3], axis=-1)
    print(f"== accuracy: default tolerance vs tol 1e-15, {len(sub['satellites'])} satellites, "
          f"{args.days:g} day(s): max position error {err.max():.3f} m ==")


def mean_fast_path(args) -> None:
    """Mean-element propagator against the numerical one: 1-year mean-a decay and unwrapped node drift of the
    numerical run (daily states converted to mean elements) and the wall time of each (both warmed up on a
    2-satellite run first, so JIT compilation and imports are not counted; the mean propagator's time is the
    best of ``--repeat`` runs)."""
    from sim.forces.atmosphere import ExponentialAtmosphere
    from sim.kernels.mean_elements import cartesian_to_mean
    from sim.propagation.fleet import ForceModel, propagate_states
    from sim.propagation.mean import STATUS_OK, propagate_mean

    earth = EarthModel()
    atm = ExponentialAtmosphere(6.967e-13, 500e3, 63822.0)
    n = args.mean_sats
    rng = np.random.default_rng(5)
    kep = np.stack([earth.re_m + rng.uniform(500e3, 600e3, n), np.full(n, 1e-3), np.deg2rad(rng.uniform(40, 98, n)),
                    rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n)], axis=1)
    s0 = keplerian_to_cartesian(kep, earth.mu_m3ps2)
    b = 0.022
    t_out = np.linspace(0.0, args.mean_years * 365.25 * 86400.0, int(args.mean_years * 365.25) + 1)
    force = ForceModel(earth, atm)
    propagate_states(force, s0[:2], t_out[:2], 100.0, 100.0 * b)  # warm-up (JIT compilation)
    t0 = time.perf_counter()
    num = propagate_states(force, s0, t_out, 100.0, 100.0 * b)
    t_num = time.perf_counter() - t0
    mean0 = cartesian_to_mean(s0, earth)
    propagate_mean(mean0[:2], t_out[:2], earth, ballistic_m2pkg=b, atmosphere=atm)  # warm-up (imports, caches)
    t_mean, mt = np.inf, None
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        mt = propagate_mean(mean0, t_out, earth, ballistic_m2pkg=b, atmosphere=atm)
        t_mean = min(t_mean, time.perf_counter() - t0)
    m_num = cartesian_to_mean(num.state_eci.reshape(-1, 6), earth).reshape(n, t_out.size, 6)
    m_an = mt.elements
    ok = (mt.status == STATUS_OK) & np.all(np.isfinite(m_num[:, [0, -1]]), axis=(1, 2))
    decay_num = m_num[ok, -1, 0] - m_num[ok, 0, 0]
    decay_an = m_an[ok, -1, 0] - m_an[ok, 0, 0]
    drift_num = np.unwrap(m_num[ok, :, 4], axis=1)[:, -1] - m_num[ok, 0, 4]
    drift_an = np.unwrap(m_an[ok, :, 4], axis=1)[:, -1] - m_an[ok, 0, 4]
    dec_err = np.abs(decay_an / decay_num - 1.0)
    drift_err = np.abs(drift_an / drift_num - 1.0)
    print(f"== mean-element propagator vs numerical: {n} satellites x {args.mean_years:g} year(s), "
          f"500-600 km, exponential drag, daily output ({ok.sum()} compared) ==")
    print(f"mean-a decay: numerical {np.median(decay_num):.1f} m (median), relative difference max "
          f"{dec_err.max() * 100:.4f} %, median {np.median(dec_err) * 100:.4f} %")
    print(f"nodal drift : numerical {np.degrees(np.median(drift_num)):.1f} deg (median), relative difference max "
          f"{drift_err.max() * 100:.5f} %, median {np.median(drift_err) * 100:.5f} %")
    print(f"wall time   : numerical {t_num:.2f} s, mean-element {t_mean:.4f} s (best of {max(1, args.repeat)}), "
          f"speed-up {t_num / t_mean:.0f}x")
    met = dec_err.max() <= 0.01 and drift_err.max() <= 0.01 and t_num / t_mean >= 100.0 and ok.all()
    print(f"acceptance (decay and node drift within 1 %, >= 100x faster): {'met' if met else 'NOT met'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sats", type=int, default=10000)
    ap.add_argument("--days", type=float, default=1.0)
    ap.add_argument("--output-step-s", type=float, default=3600.0)
    ap.add_argument("--ref-tol", type=float, default=1e-11)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--mean-sats", type=int, default=500)
    ap.add_argument("--mean-years", type=float, default=1.0)
    ap.add_argument("--skip", default="", help="comma list of parts to skip: throughput,accuracy,mean")
    args = ap.parse_args()
    skip = set(args.skip.split(","))
    if "throughput" not in skip:
        throughput(args)
    if "accuracy" not in skip:
        accuracy(args)
    if "mean" not in skip:
        mean_fast_path(args)


if __name__ == "__main__":
    main()
