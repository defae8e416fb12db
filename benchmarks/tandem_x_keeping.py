"""TerraSAR-X's ground-track keeping in ``tandem_x.toml``: normal and tangential delta-v, the tube, the Sun and Moon.

    python benchmarks/tandem_x_keeping.py                 # 1 year: J2 + drag, then with the Sun and the Moon
    python benchmarks/tandem_x_keeping.py --years 0.5 --cases j2

TerraSAR-X (the chief) is held in the 250 m ground-track tube along the whole orbit by the absolute policy that
the formation policy composes; TanDEM-X copies its burns. Printed per case, for TSX: the delta-v per year split
into tangential and normal (the inclination and node manoeuvres), the drag make-up it is measured against, the
largest cross-track distance from the reference track over the run and its RMS (over the orbit and the run), the
manoeuvre count and the wall time.

With the Sun and the Moon on, the inclination-manoeuvre budget is printed beside (a) the year-mean lunisolar
inclination rate of the orbit (:func:`constellations.sso.third_body_mean_rates`, 18:00 LTAN) times v, the floor
of an inclination-holding strategy, and (b) the figure the mission published: for a dusk-dawn orbit the Sun's
secular tilt of the plane vanishes (it goes as sin 2 (LTAN - 12 h)), which is why the TerraSAR-X orbit control
concept needs out-of-plane manoeuvres only rarely; the published TanDEM-X acquisition is the one inclination
figure of the pair found in the literature searched: a launch (DNEPR) inclination error of 0.0095 deg, corrected in
two burns with the whole acquisition taking 6.5 m/s of the 18.5 m/s budgeted (R. Kahle, DLR/GSOC, TanDEM-X blog,
"Die 20-Kilometer-Formation ist eingestellt", 20 July 2010). The 250 m tube requirement itself is D'Amico,
Arbinger, Kirschner & Campagnola, "Generation of an optimum target trajectory for the TerraSAR-X repeat
observation satellite", 18th ISSFD, Munich, 2004.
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

SCENARIO = ROOT / "constellations" / "scenarios" / "tandem_x.toml"
JULIAN_YEAR_S = 365.25 * 86400.0
#: The published figure (see the module docstring): TanDEM-X's injection inclination error, deg.
TDX_INJECTION_DI_DEG = 0.0095


def _case(third_body: bool, years: float, out: Path) -> dict:
    import pandas as pd

    from sim.jobs.run import run

    text = SCENARIO.read_text()
    if third_body:
        text = text.replace("[force_model]\n", '[force_model]\nthird_body = ["sun", "moon"]\n', 1)
    path = out / ("tsx_sunmoon.toml" if third_body else "tsx_j2.toml")
    path.write_text(text)
    t0 = time.perf_counter()
    summary = run(path, out / path.stem, years=years, progress=False)
    wall = time.perf_counter() - t0
    man = pd.read_parquet(out / path.stem / "manoeuvres.parquet")
    samples = pd.read_parquet(out / path.stem / "samples.parquet")
    tsx = next(s for s in summary["satellites"] if s.get("sat_id", s.get("id")) == "TSX")
    m = man[man["sat_id"] == "TSX"]
    s = samples[samples["sat_id"] == "TSX"]
    yrs = years
    return {"wall_s": wall, "dv_t": float(np.abs(m["dv_t_mps"]).sum()) / yrs,
            "dv_n": float(np.abs(m["dv_n_mps"]).sum()) / yrs, "dv": tsx["dv_total_mps"] / yrs,
            "drag": tsx["drag_dv_mps"] / yrs, "n_man": len(m),
            "tube_max_m": float(s["dev_ground_track_m"].max()),
            "tube_rms_m": float(np.sqrt(np.mean(s["dev_ground_track_rms_m"] ** 2))),
            "along_max_m": float(np.abs(s["dev_along_track_m"]).max()),
            "a_m": float(s["mean_a_m"].iloc[0]), "i_rad": float(s["mean_i_rad"].iloc[0]),
            "e": float(np.hypot(s["mean_ex"].iloc[0], s["mean_ey"].iloc[0]))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--years", type=float, default=1.0)
    ap.add_argument("--cases", default="j2,sunmoon", help="comma-separated: j2 (J2 + drag), sunmoon (+ Sun, Moon)")
    args = ap.parse_args()
    from constellations.sso import third_body_mean_rates
    from sim.core.constants import EarthModel

    earth = EarthModel()
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.cases.split(","):
            r = _case(case == "sunmoon", args.years, Path(tmp))
            label = "J2 + drag" if case == "j2" else "J2 + drag + Sun + Moon"
            print(f"== TerraSAR-X, {label}, {args.years:g} years ({r['wall_s']:.0f} s) ==")
            print(f"|dv| {r['dv']:.3f} m/s/yr (tangential parts {r['dv_t']:.3f}, normal parts {r['dv_n']:.3f});  "
                  f"drag make-up {r['drag']:.3f} m/s/yr;  dv / drag {r['dv'] / r['drag']:.3f}; manoeuvres {r['n_man']}")
            print(f"ground-track tube (250 m): largest cross-track distance {r['tube_max_m']:.1f} m, RMS "
                  f"{r['tube_rms_m']:.1f} m;  largest along-track deviation {r['along_max_m']:.0f} m")
            if case == "sunmoon":
                v = np.sqrt(earth.mu_m3ps2 / r["a_m"])
                rates = third_body_mean_rates(r["a_m"], r["e"], r["i_rad"], earth, ("sun", "moon"),
                                              np.datetime64("2026-01-01", "ns"), 18.0)
                idot = float(rates[3]) * JULIAN_YEAR_S
                print(f"inclination manoeuvres: {r['dv_n']:.3f} m/s/yr;  the year-mean lunisolar tilt at 18:00 LTAN "
                      f"{np.rad2deg(idot):+.5f} deg/yr is v |di/dt| = {v * abs(idot):.3f} m/s/yr;  published "
                      f"(Kahle 2010): TanDEM-X's injection inclination error {TDX_INJECTION_DI_DEG} deg = "
                      f"{v * np.deg2rad(TDX_INJECTION_DI_DEG):.2f} m/s once")


if __name__ == "__main__":
    main()
