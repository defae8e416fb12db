"""``keepsim screen`` (sim.jobs.screen): tables, CDMs, errors; the scenario's screening settings."""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sim.core.errors import KeepsimError
from sim.jobs.screen import screen_main

SCENARIOS = Path(__file__).resolve().parents[2] / "constellations" / "scenarios"
DEBRIS = SCENARIOS / "walker_24_550_debris.toml"
COLUMNS = {"primary_id", "secondary_id", "tca_ns", "miss_m", "miss_r_m", "miss_t_m", "miss_n_m", "miss_xi_m",
           "miss_zeta_m", "relative_speed_mps", "pc", "above_threshold"}


def _args(out, days=2.0, catalog=None, pc=None, scenario=DEBRIS):
    return types.SimpleNamespace(scenario=str(scenario), catalog=catalog, days=days, out=str(out), pc_threshold=pc)


def test_screen_writes_conjunctions_and_cdms(tmp_path, capsys):
    """Two days of the bundled debris scenario: the planted encounter of day 1.6 is above threshold and has a
    CDM that reads back with the table's TCA, miss and Pc."""
    from sim.io.ccsds import read_cdm

    assert screen_main(_args(tmp_path)) == 0
    assert "above threshold" in capsys.readouterr().out
    table = pd.read_parquet(tmp_path / "conjunctions.parquet")
    assert COLUMNS <= set(table.columns) and len(table) >= 1
    above = table[table["above_threshold"]]
    assert len(above) >= 1 and np.all(above["pc"] > 1e-4)
    np.testing.assert_allclose(np.linalg.norm(table[["miss_r_m", "miss_t_m", "miss_n_m"]], axis=1), table["miss_m"],
                               rtol=1e-9)
    cdms = sorted((tmp_path / "cdm").glob("*.cdm"))
    assert len(cdms) == len(above)
    cdm = read_cdm(cdms[0])
    row = above.iloc[0]
    assert cdm.miss_distance_m == pytest.approx(row["miss_m"], rel=1e-6)
    assert cdm.collision_probability == pytest.approx(row["pc"], rel=1e-6)
    epoch = np.datetime64("2026-01-01T00:00:00", "ns")
    assert abs(int((cdm.tca - epoch) / np.timedelta64(1, "ns")) - int(row["tca_ns"])) < 2000
    np.testing.assert_allclose(cdm.relative_position_rtn_m, row[["miss_r_m", "miss_t_m", "miss_n_m"]].to_numpy(float),
                               atol=1e-5)
    # written now (UTC), not at the scenario epoch; states rotated to the EME2000 they are labelled with
    assert abs(cdm.creation_date - np.datetime64("now", "ns")) < np.timedelta64(10, "m")
    assert cdm.object1.ref_frame == cdm.object2.ref_frame == "EME2000"
    assert "rotated to EME2000" in cdm.object1.comments[0]


def test_pc_threshold_override_and_external_catalogue(tmp_path):
    """A lower threshold flags more encounters; --catalog replaces the scenario's catalogue."""
    screen_main(_args(tmp_path / "a", days=1.0, pc=1e-30))
    a = pd.read_parquet(tmp_path / "a" / "conjunctions.parquet")
    assert a["above_threshold"].sum() >= (a["pc"] > 1e-30).sum() > 0
    empty = tmp_path / "none.tle"
    empty.write_text("# no objects\n")
    screen_main(_args(tmp_path / "b", days=1.0, catalog=str(empty)))
    b = pd.read_parquet(tmp_path / "b" / "conjunctions.parquet")
    assert not b["secondary_id"].str.contains("DEBRIS|PLANTED").any()


def test_screen_errors_name_the_argument(tmp_path):
    with pytest.raises(KeepsimError, match="--days"):
        screen_main(_args(tmp_path, days=0.0))
    with pytest.raises(KeepsimError, match="--catalog"):
        screen_main(_args(tmp_path, catalog=str(tmp_path / "missing.tle")))
    with pytest.raises(KeepsimError, match="--pc-threshold"):
        screen_main(_args(tmp_path, pc=2.0))


def test_screening_config_from_the_scenario():
    from sim.conjunction.predict import ScreeningConfig
    from sim.io.scenario.loader import load_scenario

    sc = load_scenario(DEBRIS)
    cfg = ScreeningConfig.from_scenario(sc.screening)
    assert cfg.volume.semi_axes_rtn_m == (500.0, 17000.0, 20000.0)
    assert cfg.horizon_s == 1.5 * 86400.0 and cfg.interval_s == 86400.0 and cfg.step_s == 60.0
    assert cfg.sigma_rtn_m == (100.0, 300.0, 100.0) and cfg.miss_limit_m is None
    assert Path(sc.screening.catalog_file).name == "debris_550.tle"


EXTERNAL = Path(__file__).resolve().parents[3] / "shared" / "reference" / "external"
needs_external = pytest.mark.skipif(not EXTERNAL.is_dir(), reason="shared/reference/external not beside the clone")


@needs_external
def test_catalogue_objects_sgp4_cannot_propagate_are_counted_and_listed(tmp_path, capsys):
    """Skyfield's 27-object stations file of 2024-05 at the 2026 scenario epoch: 18 fail SGP4 (they are counted,
    the first ten named, and left out); the 9 kept are 600 days old, beyond STALE_ELEMENTS_DAYS (a warning)."""
    from sim.jobs.screen import LIST_MAX, STALE_ELEMENTS_DAYS

    assert screen_main(_args(tmp_path, days=0.2, catalog=str(EXTERNAL / "tle" / "stations_2024-05.tle"))) == 0
    cap = capsys.readouterr()
    assert "9 of 27 catalogue objects screened (18 dropped: SGP4 fails)" in cap.out
    dropped, stale = cap.err.strip().splitlines()
    assert dropped.startswith("keepsim screen: warning: 18 of 27 catalogue objects dropped")
    assert "CSS (TIANHE) (error 6: decayed" in dropped and f"and {18 - LIST_MAX} more" in dropped
    assert f"9 screened catalogue objects have element sets more than {STALE_ELEMENTS_DAYS:g} days" in stale
    assert "25544 ISS (ZARYA) (+601." in stale


@needs_external
def test_starlink_catalogue_check_finds_the_81_objects_sgp4_cannot_propagate():
    """9,341 real Starlink element sets of 2026-01-13 at 2026-01-01: 81 fail SGP4 (SOURCES.md), none is stale."""
    from sim.io.tle import read_catalogue
    from sim.jobs.screen import check_catalogue

    cat = read_catalogue(EXTERNAL / "tle" / "starlink_2026-01-13.tle")
    check = check_catalogue(cat, np.datetime64("2026-01-01T00:00:00", "ns"), 1.0)
    assert (check.read, len(check.dropped), len(check.kept), len(check.stale)) == (9341, 81, 9260, 0)
    assert all("error" in why for _, why in check.dropped)
