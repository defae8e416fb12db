"""Keeping budgets with the Sun, the Moon and SRP on: the mean-element fast path against heyoka.

    python benchmarks/lunisolar_budgets.py              # both cases, 1 year, both fidelities
    python benchmarks/lunisolar_budgets.py --years 0.5 --cases walker

Two cases, each run with ``fidelity = "numerical"`` (heyoka throughout) and ``"mean"`` (coasting arcs on the
semi-analytic mean elements with the orbit-averaged lunisolar tide and SRP), absolute keeping:

- ``walker``: the bundled 24-satellite shell (``walker_24_550.toml``) with ``third_body = ["sun", "moon"]``
  and ``srp = true`` (C_R 1.3 on the drag area): the along-track box, i.e. the drag make-up, with the tide's
  phase drift on top;
- ``sso``: ``sso_microsat.toml`` (600 km, 10:30, the Sun and the Moon on) with 16 satellites in its plane and
  the 60 s LTAN window: the inclination trims that hold the local time against the Sun's tilt of the orbit.

Printed: delta-v per satellite per year of each fidelity, its normal part, manoeuvres, wall time, and the
relative difference of the mean path (the fast path is meant to stay within 2 %).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCEN = ROOT / "constellations" / "scenarios"


def _walker(fidelity: str) -> str:
    text = (SCEN / "walker_24_550.toml").read_text()
    text = text.replace("[force_model]\n", f'[force_model]\nfidelity = "{fidelity}"\nthird_body = ["sun", "moon"]\n'
                        "srp = true\n", 1)
    return text.replace('[policy]\nkind = "deadband"', '[policy]\nkind = "absolute"')


def _sso(fidelity: str) -> str:
    text = (SCEN / "sso_microsat.toml").read_text()  # already with the Sun and the Moon
    text = text.replace("[force_model]\n", f'[force_model]\nfidelity = "{fidelity}"\n', 1)
    return text.replace("total = 1\n", "total = 16\n")


CASES = {"walker": _walker, "sso": _sso}


def _budget(out: Path, years: float) -> tuple[float, float, int]:
    import pandas as pd

    man = pd.read_parquet(out / "manoeuvres.parquet")
    samples = pd.read_parquet(out / "samples.parquet", columns=["sat_id"])
    n_sat = samples["sat_id"].nunique()
    ex = man[man["status"] == "executed"] if len(man) else man
    dv = float(ex["dv_mps"].sum()) / n_sat / years if len(ex) else 0.0
    dvn = float(ex["dv_n_mps"].abs().sum()) / n_sat / years if len(ex) else 0.0
    return dv, dvn, len(ex)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--years", type=float, default=1.0)
    p.add_argument("--cases", default="walker,sso")
    a = p.parse_args()
    from sim.jobs.run import run

    for case in [c.strip() for c in a.cases.split(",")]:
        rows = {}
        for fid in ("numerical", "mean"):
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / f"{case}.toml"
                path.write_text(CASES[case](fid))
                t0 = time.perf_counter()
                run(path, Path(tmp) / "out", years=a.years, policy="absolute", progress=False)
                wall = time.perf_counter() - t0
                rows[fid] = (*_budget(Path(tmp) / "out", a.years), wall)
        print(f"== {case}: absolute keeping, Sun + Moon{' + SRP' if case == 'walker' else ''}, {a.years:g} year(s) ==")
        for fid, (dv, dvn, n, wall) in rows.items():
            print(f"{fid:<10} dv/sat/yr {dv:7.3f} m/s (normal {dvn:6.3f})  manoeuvres {n:5d}  wall {wall:7.1f} s")
        ref = rows["numerical"][0]
        if ref > 0:
            print(f"mean - numerical: {100 * (rows['mean'][0] - ref) / ref:+.2f} % of the numerical budget", flush=True)


if __name__ == "__main__":
    main()
