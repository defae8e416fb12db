"""What the Sun and the Moon do to a sun-synchronous orbit: inclination and local-time drift per year.

    python benchmarks/sso_inclination.py                  # the bundled sso_700_1030.toml, both fidelities
    python benchmarks/sso_inclination.py --years 0.5 --fidelity numerical
    python benchmarks/sso_inclination.py --irs            # also the published IRS case (817 km, 10:30 descending)

The bundled scenario (700 km, ascending node at 10:30 mean solar time, uncontrolled) is run for a year with
the forces switched on one at a time; the drift of the mean inclination and of the mean-solar local time of
the ascending node are their changes from the first to the last sample of the recorded mean elements
(``samples.parquet``), per year.
The last column is the classical first-order theory, independent of the propagators: the quadrupole tide of
each body averaged over the (circular) satellite orbit, ``dh/dt = -(3 mu_b / (2 n d^3)) (h.s)(h x s)``
(Milankovitch form), integrated along the year with the node held at the scenario's local time and the
bodies where the ephemerides put them.

With ``--irs`` the same is done for the orbit of the Indian Remote Sensing satellites (817 km, descending node
at 10:30, i.e. ascending at 22:30), whose operators report an inclination decrease of about 0.034 deg per
year (see the README's cross-check paragraph).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCENARIO = ROOT / "constellations" / "scenarios" / "sso_700_1030.toml"
VARIANTS = (
    ("J2-J4 + drag", "[]", "false"),
    ("+ Sun", '["sun"]', "false"),
    ("+ Moon", '["moon"]', "false"),
    ("+ Sun + Moon", '["sun", "moon"]', "false"),
    ("+ Sun + Moon + SRP", '["sun", "moon"]', "true"),
)
from sim.core.constants import JULIAN_YEAR_S as YEAR_S  # noqa: E402  (after the path set-up)

#: Satellites flown in the one plane (slots spread in phase): the engine's mean-element fast path only takes
#: groups of at least 16 satellites sharing a clock (``MEAN_MIN_GROUP``); the drifts are their mean.
GROUP = 16


def _variant_text(text: str, bodies: str, srp: str, fidelity: str, altitude_km: float | None,
                  ltan_h: float | None) -> str:
    out = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        if key == "third_body":
            line = f"third_body = {bodies}"
        elif key == "srp":
            line = f"srp = {srp}\nfidelity = \"{fidelity}\""
        elif key == "altitude_km" and altitude_km is not None:
            line = f"altitude_km = {altitude_km}"
        elif key == "ltan_h" and ltan_h is not None:
            line = f"ltan_h = {ltan_h}"
        elif key == "total":  # the mean-element fast path takes groups of >= 16 satellites on one clock
            line = f"total = {GROUP}"
        out.append(line)
    return "\n".join(out) + "\n"


def _slopes_per_year(samples) -> tuple[float, float]:
    """Change per year of the mean inclination (deg/yr) and of the mean-solar LTAN (s/yr) from the first to the
    last sample, averaged over the satellites (a change over the span, not a fitted slope: the semi-annual and
    monthly terms would tilt a least-squares line)."""
    from sim.core.time import parse_epoch_utc
    from sim.kernels.sun import local_time_of_ascending_node_s

    epoch = parse_epoch_utc(_EPOCH[0])
    dis, dls = [], []
    for _, s in samples[samples["status"] == "active"].groupby("sat_id"):
        s = s.sort_values("t_ns")
        t = s["t_ns"].to_numpy() / 1e9
        inc = np.rad2deg(s["mean_i_rad"].to_numpy())
        lt = local_time_of_ascending_node_s(s["mean_raan_rad"].to_numpy(), epoch, t)
        lt = np.unwrap(lt * 2 * np.pi / 86400.0) * 86400.0 / (2 * np.pi)
        span_yr = (t[-1] - t[0]) / YEAR_S
        dis.append((inc[-1] - inc[0]) / span_yr)
        dls.append((lt[-1] - lt[0]) / span_yr)
    return float(np.mean(dis)), float(np.mean(dls))


_EPOCH = ["2026-03-01T00:00:00Z"]


def theory_di_deg_per_year(altitude_m: float, ltan_h: float, epoch: str, bodies: tuple[str, ...],
                           years: float = 1.0) -> float:
    """Mean inclination drift (deg/yr) of a circular SSO held at ``ltan_h`` from the averaged quadrupole tide.

    ``dh_hat/dt = -(3 mu_b / (2 n d^3)) (h_hat . s_hat)(h_hat x s_hat)`` and ``cos i = h_hat . z``, integrated
    over ``years`` with daily steps (the Moon's monthly terms average out over the span).
    """
    from constellations.sso import sun_synchronous_inclination_rad
    from sim.core.constants import DEFAULT_EARTH
    from sim.core.time import parse_epoch_utc
    from sim.forces.third_body import MU_M3PS2, position_m
    from sim.kernels.sun import raan_for_ltan_rad

    earth = DEFAULT_EARTH
    a = earth.re_m + altitude_m
    n = np.sqrt(earth.mu_m3ps2 / a**3)
    inc = float(sun_synchronous_inclination_rad(a, 0.0, earth))
    ep = parse_epoch_utc(epoch)
    t = np.arange(0.0, years * YEAR_S, 3600.0 * 6)
    raan = raan_for_ltan_rad(ltan_h, ep, t)
    h = np.stack([np.sin(inc) * np.sin(raan), -np.sin(inc) * np.cos(raan), np.full_like(t, np.cos(inc))], axis=1)
    didt = np.zeros_like(t)
    for b in bodies:
        s = position_m(b, ep, t)
        d = np.linalg.norm(s, axis=1)
        sh = s / d[:, None]
        hs = np.sum(h * sh, axis=1)
        cross_z = h[:, 0] * sh[:, 1] - h[:, 1] * sh[:, 0]
        # cos i' = z . dh/dt  ->  di/dt = -(z . dh/dt) / sin i
        didt += (3.0 * MU_M3PS2[b] / (2.0 * n * d**3)) * hs * cross_z / np.sin(inc)
    return float(np.rad2deg(np.mean(didt)) * YEAR_S)


def run_case(title: str, years: float, fidelities: list[str], altitude_km: float | None = None,
             ltan_h: float | None = None) -> None:
    import pandas as pd

    from sim.jobs.run import run

    text = SCENARIO.read_text()
    alt = altitude_km if altitude_km is not None else 700.0
    lt = ltan_h if ltan_h is not None else 10.5
    print(f"== {title}: {alt:g} km, ascending node at {lt:g} h mean solar time, {years:g} year(s), uncontrolled ==")
    print(f"{'forces':<22}" + "".join(f"{f + ' di/dt':>18}{f + ' dLTAN/dt':>20}{'wall':>8}" for f in fidelities)
          + f"{'theory di/dt':>16}")
    for label, bodies, srp in VARIANTS:
        row = f"{label:<22}"
        for fid in fidelities:
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "case.toml"
                path.write_text(_variant_text(text, bodies, srp, fid, altitude_km, ltan_h))
                t0 = time.perf_counter()
                run(path, Path(tmp) / "out", years=years, progress=False)
                wall = time.perf_counter() - t0
                samples = pd.read_parquet(Path(tmp) / "out" / "samples.parquet")
            di, dl = _slopes_per_year(samples)
            row += f"{di:>13.5f} deg{dl:>16.1f} s/yr{wall:>7.1f}s"
        names = tuple(b.strip(' "') for b in bodies.strip("[]").split(",") if b.strip())
        th = theory_di_deg_per_year(alt * 1e3, lt, _EPOCH[0], names, years) if names else 0.0
        row += f"{th:>12.5f} deg"
        print(row, flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--years", type=float, default=1.0)
    p.add_argument("--fidelity", choices=("numerical", "mean", "both"), default="both")
    p.add_argument("--irs", action="store_true", help="also the IRS orbit (817 km, 22:30 ascending)")
    a = p.parse_args()
    fids = ["numerical", "mean"] if a.fidelity == "both" else [a.fidelity]
    run_case("bundled sso_700_1030.toml", a.years, fids)
    if a.irs:
        run_case("IRS orbit", a.years, fids, altitude_km=817.0, ltan_h=22.5)


if __name__ == "__main__":
    main()
