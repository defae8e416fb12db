"""The one-satellite absolute-keeping scenario the keeping tests share (550 km, 53 deg, exponential drag), and its
runner."""

from __future__ import annotations

import pandas as pd

from tests.scenarios import EXPONENTIAL_500KM_KEYS, SPACECRAFT_260KG

#: ``.format(name=, days=, drag=, spacecraft=, i_deg=, policy=)`` (see :func:`one_satellite`).
ONE_SATELLITE = ("""
[scenario]
name = "{name}"
epoch_utc = "2026-01-01T00:00:00Z"
duration_days = {days}
seed = 1
[force_model]
j2 = true
drag = {drag}
""" + EXPONENTIAL_500KM_KEYS + """[spacecraft]
""" + SPACECRAFT_260KG + """{spacecraft}
[[satellites]]
id = "SAT"
elements = "mean"
altitude_km = 550.0
e = 0.0
i_deg = {i_deg}
raan_deg = 0.0
argp_deg = 0.0
mean_anomaly_deg = 0.0
[policy]
kind = "absolute"
check_interval_s = 21600.0
[policy.absolute]
{policy}
[output]
sample_step_s = 1800.0
""")


def one_satellite(days: float, *, policy: str = "", drag: str = "true", i_deg: float = 53.0, spacecraft: str = "",
                  name: str = "single-absolute") -> str:
    """The scenario's text: ``policy`` lines go into ``[policy.absolute]``, ``spacecraft`` lines into
    ``[spacecraft]``; ``drag`` is ``"true"`` or ``"false"``."""
    return ONE_SATELLITE.format(name=name, days=days, drag=drag, spacecraft=spacecraft, i_deg=i_deg, policy=policy)


def boxed(days: float, box_km: float, extra: str = "") -> str:
    """:func:`one_satellite` with drag and an along-track box of ``box_km`` (``extra``: more policy lines)."""
    return one_satellite(days, policy=f"along_track_box_km = {box_km}\n{extra}")


def run_tables(tmp_path, text, name="s"):
    """Run ``text`` in ``tmp_path / name``: ``(summary, samples, manoeuvres, events)``."""
    from sim.jobs.run import run

    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    out = tmp_path / name
    summary = run(path, out, progress=False)
    return summary, pd.read_parquet(out / "samples.parquet"), pd.read_parquet(out / "manoeuvres.parquet"), \
        pd.read_parquet(out / "events.parquet")
