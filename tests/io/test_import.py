"""``[[imports]]``: initial states from TLE, OMM and OEM files become explicit Cartesian satellites."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as st
from sgp4.api import WGS72, Satrec, jday

from sim.core.constants import EarthModel
from sim.core.errors import ScenarioError
from sim.io.ccsds import OemSegment, write_oem
from sim.io.imports import (
    ImportFileError,
    detect_format,
    frame_to_teme_matrix,
    hermite_interpolate,
    lagrange_interpolate,
    read_import,
)
from sim.io.scenario.loader import load_scenario, load_scenario_text
from sim.jobs.assemble import build_setup
from sim.jobs.run import load_run_scenario
from sim.kernels.elements import keplerian_to_cartesian
from sim.kernels.rotations import eme2000_to_teme_matrix
from tests.scenarios import import_scenario_head
from tests.tolerances import ONE_MM, ONE_MM_PER_S

TLE_DIR = Path(__file__).resolve().parents[1] / "reference" / "tle"
EARTH = EarthModel()


def scenario(tmp_path, epoch: str, imports: str, extra: str = "") -> Path:
    path = tmp_path / "scn.toml"
    path.write_text(import_scenario_head(epoch) + extra + imports)
    return path


def fleet_state(path) -> dict:
    setup = build_setup(load_run_scenario(path))
    return dict(zip(setup.fleet.ids, setup.fleet.state_eci, strict=True))


def sgp4_state(line1: str, line2: str, epoch: str) -> np.ndarray:
    sat = Satrec.twoline2rv(line1, line2, WGS72)
    y, mo, d = (int(x) for x in epoch[:10].split("-"))
    h, mi, s = (float(x) for x in epoch[11:].rstrip("Z").split(":"))
    jd, fr = jday(y, mo, d, int(h), int(mi), s)
    e, r, v = sat.sgp4(jd, fr)
    assert e == 0
    return np.array([*r, *v]) * 1e3


# -- TLE and OMM -----------------------------------------------------------------------------------------
def test_tle_import_matches_sgp4_at_the_scenario_epoch(tmp_path):
    shutil.copy(TLE_DIR / "two_objects.3le", tmp_path)
    epoch = "2006-06-26T00:00:00Z"
    path = scenario(tmp_path, epoch, '[[imports]]\nfile = "two_objects.3le"\nobjects = ["DELTA 1 DEB"]\n')
    states = fleet_state(path)
    lines = (TLE_DIR / "two_objects.3le").read_text().splitlines()
    assert list(states) == ["DELTA 1 DEB"]
    ref = sgp4_state(lines[4], lines[5], epoch)
    assert np.linalg.norm(states["DELTA 1 DEB"][:3] - ref[:3]) < ONE_MM
    assert np.linalg.norm(states["DELTA 1 DEB"][3:] - ref[3:]) < ONE_MM_PER_S


def test_eccentric_object_is_refused_by_name(tmp_path):
    shutil.copy(TLE_DIR / "two_objects.3le", tmp_path)
    msg = one_error(scenario(tmp_path, "2006-06-26T00:00:00Z", '[[imports]]\nfile = "two_objects.3le"\n'))
    assert "imports[0].file: 'VANGUARD 1' has eccentricity 0.18" in msg and "objects = [" in msg


def test_omm_import_selects_objects_prefixes_ids_and_uses_its_own_epoch(tmp_path):
    shutil.copy(TLE_DIR / "two_objects.omm.kvn", tmp_path)
    imports = ('[[imports]]\nfile = "two_objects.omm.kvn"\nobjects = ["6251"]\nid_prefix = "DEB"\n'
               'epoch_utc = "2006-06-27T12:00:00Z"\nmass_kg = 5.0\n')
    path = scenario(tmp_path, "2006-06-26T00:00:00Z", imports)
    scn = load_run_scenario(path)
    assert scn.imports == () and [s.id for s in scn.satellites] == ["DEB-DELTA 1 DEB"]
    sat = scn.satellites[0]
    assert sat.element_set == "cartesian" and sat.elements == "osculating" and sat.spacecraft.mass_kg == 5.0
    lines = (TLE_DIR / "two_objects.3le").read_text().splitlines()
    ref = sgp4_state(lines[4], lines[5], "2006-06-27T12:00:00Z")  # the state at epoch_utc, relabelled
    assert np.linalg.norm(np.array(sat.r_eci_m) - ref[:3]) < 1.0  # OMM digits vs TLE digits


def test_resolved_scenario_no_longer_needs_the_file(tmp_path):
    shutil.copy(TLE_DIR / "two_objects.3le", tmp_path)
    path = scenario(tmp_path, "2006-06-26T00:00:00Z", '[[imports]]\nfile = "two_objects.3le"\nobjects = ["6251"]\n')
    scn = load_scenario(path)
    text = tomli_w.dumps(scn.resolved_dict())
    assert "imports" not in text and "two_objects" not in text
    again = load_scenario_text(text, str(tmp_path / "other" / "resolved.toml"))
    assert again.satellites == scn.satellites


# -- OEM --------------------------------------------------------------------------------------------------
def kepler_track(t_s: np.ndarray, a_m=EARTH.re_m + 700e3, e=0.01) -> np.ndarray:
    n = np.sqrt(EARTH.mu_m3ps2 / a_m**3)
    kep = np.array([[a_m, e, 1.2, 0.3, 0.4, 0.5 + n * t] for t in t_s])
    return keplerian_to_cartesian(kep, EARTH.mu_m3ps2)


def write_track(path, t_s, states, epoch="2026-01-01T00:00:00", frame="TEME", name="SAT-1", **kw):
    ep = np.datetime64(epoch, "ns")
    seg = OemSegment(name, "2026-001A", ep, (np.asarray(t_s) * 1e9).astype(np.int64), states[:, :3], states[:, 3:],
                     ref_frame=frame, **kw)
    write_oem(path, [seg], creation_date=ep)
    return seg


def test_oem_import_at_a_node_gives_the_node_state(tmp_path):
    t = np.arange(0.0, 1200.0, 60.0)
    x = kepler_track(t)
    write_track(tmp_path / "states.oem", t, x)
    path = scenario(tmp_path, "2026-01-01T00:05:00Z", '[[imports]]\nfile = "states.oem"\n')
    got = fleet_state(path)["SAT-1"]
    assert np.linalg.norm(got[:3] - x[5, :3]) < ONE_MM and np.linalg.norm(got[3:] - x[5, 3:]) < 1e-6


@pytest.mark.parametrize("method", [None, "HERMITE", "LAGRANGE"])
def test_oem_interpolated_between_nodes_matches_the_orbit(tmp_path, method):
    t = np.arange(0.0, 1800.0, 60.0)
    write_track(tmp_path / "s.oem", t, kepler_track(t), interpolation=method,
                interpolation_degree=None if method is None else 7)
    ep = np.datetime64("2026-01-01T00:00:00", "ns") + np.timedelta64(777_250, "ms")
    got = read_import(tmp_path / "s.oem", "oem", ep)[0].state_eci
    ref = kepler_track(np.array([777.25]))[0]
    assert np.linalg.norm(got[:3] - ref[:3]) < ONE_MM
    assert np.linalg.norm(got[3:] - ref[3:]) < 1e-6


def test_segment_boundary_takes_the_later_segment(tmp_path):
    t = np.arange(0.0, 600.0, 60.0)
    x = kepler_track(t)
    ep = np.datetime64("2026-01-01T00:00:00", "ns")
    after = x[5:].copy()
    after[:, 4] += 1.0  # a 1 m/s burn at t = 300 s
    segs = [OemSegment("S", "S", ep, (t[:6] * 1e9).astype(np.int64), x[:6, :3], x[:6, 3:], ref_frame="TEME"),
            OemSegment("S", "S", ep + np.timedelta64(300, "s"), ((t[5:] - 300) * 1e9).astype(np.int64),
                       after[:, :3], after[:, 3:], ref_frame="TEME")]
    write_oem(tmp_path / "b.oem", segs, creation_date=ep)
    got = read_import(tmp_path / "b.oem", None, ep + np.timedelta64(300, "s"))[0].state_eci
    np.testing.assert_allclose(got, after[0], atol=1e-9)


def test_eme2000_oem_is_rotated_to_teme(tmp_path):
    # Vallado, Crawford, Hujsak & Kelso, "Revisiting Spacetrack Report #3", AIAA 2006-6753, appendix C:
    # the same position in J2000 (IAU-76/FK5) and in TEME, 2000-06-28 15:08:51.655 UTC, km.
    ep = "2000-06-28T15:08:51.655"
    r_j2000 = np.array([3961.7442603, 6010.2156109, 4619.3625758]) * 1e3
    r_teme = np.array([3961.0035498, 6010.7511740, 4619.3009301]) * 1e3
    assert np.linalg.norm(eme2000_to_teme_matrix(np.datetime64(ep)) @ r_j2000 - r_teme) < 5.0  # m
    state = np.array([[*r_j2000, -3000.0, 4000.0, 5000.0]])
    write_track(tmp_path / "j.oem", [0.0], state, epoch=ep, frame="EME2000")
    got = read_import(tmp_path / "j.oem", None, np.datetime64(ep, "ns"))[0].state_eci
    m = frame_to_teme_matrix("EME2000", np.datetime64(ep, "ns"))
    np.testing.assert_allclose(got, np.r_[m @ r_j2000, m @ state[0, 3:]], atol=1e-6)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=8, max_size=8), st.floats(0.0, 4.0))
def test_hermite_and_lagrange_are_exact_for_polynomials(coef, x):
    p = np.polynomial.Polynomial(coef)  # degree 7: 4 Hermite nodes or 8 Lagrange nodes reproduce it
    nodes4, nodes8 = np.array([0.0, 1.0, 2.5, 4.0]), np.linspace(0.0, 4.0, 8)
    val, der = hermite_interpolate(nodes4, p(nodes4)[:, None], p.deriv()(nodes4)[:, None], x)
    scale = 1.0 + np.max(np.abs(p(np.linspace(0, 4, 50))))
    assert abs(val[0] - p(x)) < 1e-9 * scale and abs(der[0] - p.deriv()(x)) < 1e-8 * scale
    val, der = lagrange_interpolate(nodes8, p(nodes8)[:, None], x)
    assert abs(val[0] - p(x)) < 1e-9 * scale and abs(der[0] - p.deriv()(x)) < 1e-8 * scale


# -- errors: one line each, naming the field ---------------------------------------------------------------
def one_error(path) -> str:
    with pytest.raises(ScenarioError) as e:
        build_setup(load_run_scenario(path))
    assert len(e.value.messages) == 1, e.value.messages
    return e.value.messages[0]


def test_bad_checksum_names_the_import_and_the_tle_field(tmp_path):
    lines = (TLE_DIR / "two_objects.3le").read_text().splitlines()
    lines[2] = lines[2][:-1] + str((int(lines[2][-1]) + 1) % 10)
    (tmp_path / "bad.tle").write_text("\n".join(lines) + "\n")
    msg = one_error(scenario(tmp_path, "2006-06-26T00:00:00Z", '[[imports]]\nfile = "bad.tle"\n'))
    assert "scn.toml:" in msg and "imports[0].file: bad.tle:3: TLE line 2 checksum" in msg


@pytest.mark.parametrize("content, field, words", [
    (b"\xff\xfe garbage", "imports[0].file", "not a text file"),
    (b"CCSDS_OEM_VERS = 2.0\nCREATION_DATE = 2026-01-01T00:00:00\n", "imports[0].file", "ORIGINATOR"),
    (b"1 00005U garbage\n", "imports[0].file", "TLE"),
])
def test_malformed_files_give_one_line(tmp_path, content, field, words):
    (tmp_path / "x.dat").write_bytes(content)
    msg = one_error(scenario(tmp_path, "2026-01-01T00:00:00Z", '[[imports]]\nfile = "x.dat"\n'))
    assert f": {field}: " in msg and words in msg


def test_epoch_outside_the_ephemeris_names_epoch_utc(tmp_path):
    t = np.arange(0.0, 600.0, 60.0)
    write_track(tmp_path / "s.oem", t, kepler_track(t))
    msg = one_error(scenario(tmp_path, "2026-01-02T00:00:00Z", '[[imports]]\nfile = "s.oem"\n'))
    assert ": imports[0].epoch_utc: s.oem: " in msg and "outside the ephemeris" in msg


def test_unsupported_frame_missing_file_unknown_object_and_format_mismatch(tmp_path):
    t = np.arange(0.0, 600.0, 60.0)
    write_track(tmp_path / "f.oem", t, kepler_track(t), frame="ITRF2000")
    ep = "2026-01-01T00:01:00Z"
    assert "REF_FRAME 'ITRF2000' is not supported" in one_error(scenario(tmp_path, ep, '[[imports]]\nfile = "f.oem"\n'))
    assert "imports[0].file: file not found" in one_error(scenario(tmp_path, ep, '[[imports]]\nfile = "no.oem"\n'))
    write_track(tmp_path / "s.oem", t, kepler_track(t))
    msg = one_error(scenario(tmp_path, ep, '[[imports]]\nfile = "s.oem"\nobjects = ["SAT-1", "SAT-9"]\n'))
    assert "imports[0].objects[1]: no object 'SAT-9'" in msg
    shutil.copy(TLE_DIR / "two_objects.3le", tmp_path)
    msg = one_error(scenario(tmp_path, ep, '[[imports]]\nfile = "two_objects.3le"\nformat = "oem"\n'))
    assert "imports[0].file" in msg and "CCSDS_OEM_VERS" in msg and "read as OEM" in msg


def test_imported_id_clashing_with_an_explicit_satellite(tmp_path):
    t = np.arange(0.0, 600.0, 60.0)
    write_track(tmp_path / "s.oem", t, kepler_track(t))
    explicit = ('[[satellites]]\nid = "SAT-1"\naltitude_km = 500.0\ne = 0.0\ni_deg = 10.0\nraan_deg = 0.0\n'
                'argp_deg = 0.0\nmean_anomaly_deg = 0.0\n')
    msg = one_error(scenario(tmp_path, "2026-01-01T00:01:00Z", '[[imports]]\nfile = "s.oem"\n', explicit))
    assert "imports[0].id_prefix: imported id 'SAT-1' is already used by satellites[0].id" in msg


def test_state_below_the_floor_is_refused(tmp_path):
    t = np.arange(0.0, 600.0, 60.0)
    low = kepler_track(t, a_m=EARTH.re_m + 120e3, e=0.0)
    write_track(tmp_path / "low.oem", t, low)
    msg = one_error(scenario(tmp_path, "2026-01-01T00:01:00Z", '[[imports]]\nfile = "low.oem"\n'))
    assert "imports[0].file: 'SAT-1' is at altitude 120" in msg


def test_omm_xml_gives_the_tle_state(tmp_path):
    for name in ("two_objects.omm.xml", "two_objects.3le"):
        shutil.copy(TLE_DIR / name, tmp_path)
    ep = np.datetime64("2006-06-26T00:00:00", "ns")
    xml = read_import(tmp_path / "two_objects.omm.xml", None, ep, ["DELTA 1 DEB"])[0]
    tle = read_import(tmp_path / "two_objects.3le", "tle", ep, ["6251"])[0]
    assert xml.name == tle.name == "DELTA 1 DEB" and "SGP4" in xml.how
    assert np.linalg.norm(xml.state_eci[:3] - tle.state_eci[:3]) < 1.0  # OMM digits vs TLE digits, m


EXTERNAL = Path(__file__).resolve().parents[3] / "shared" / "reference" / "external"
needs_external = pytest.mark.skipif(not EXTERNAL.is_dir(), reason="shared/reference/external not beside the clone")


def test_xml_oem_is_imported_as_an_oem(tmp_path):
    """An XML OEM (written here by the independent ``ccsds-ndm`` from keepsim's KVN) is recognised as an OEM
    and interpolated like the KVN file."""
    ndm = pytest.importorskip("ccsds_ndm.ndm_io")
    from ccsds_ndm.mapping import NDMFileFormats

    t = np.arange(0.0, 1200.0, 60.0)
    x = kepler_track(t)
    write_track(tmp_path / "states.oem", t, x)
    io = ndm.NdmIo()
    (tmp_path / "states.xml").write_text(io.to_string(io.from_path(tmp_path / "states.oem"), NDMFileFormats.XML))
    assert detect_format((tmp_path / "states.xml").read_text()) == "oem"
    ep = np.datetime64("2026-01-01T00:05:30", "ns")
    kvn, xml = (read_import(tmp_path / n, None, ep)[0] for n in ("states.oem", "states.xml"))
    assert xml.how.startswith("OEM") and np.linalg.norm(xml.state_eci[:3] - kvn.state_eci[:3]) < ONE_MM


@needs_external
def test_objects_are_selected_before_propagating(tmp_path):
    """Skyfield's 2024 stations file at a 2026 epoch: 18 of 27 objects fail SGP4 (decayed, eccentricity out
    of range). Selecting the ISS must not propagate (and fail on) the others; selecting a failing one names it."""
    shutil.copy(EXTERNAL / "tle" / "stations_2024-05.tle", tmp_path)
    ep = np.datetime64("2026-01-01T00:00:00", "ns")
    got = read_import(tmp_path / "stations_2024-05.tle", None, ep, ["ISS (ZARYA)"])
    assert [s.name for s in got] == ["ISS (ZARYA)"] and "SGP4" in got[0].how
    with pytest.raises(ImportFileError, match=r"SGP4 cannot propagate 'CSS \(TIANHE\)'"):
        read_import(tmp_path / "stations_2024-05.tle", None, ep, ["48274"])
    with pytest.raises(ImportFileError, match="SGP4 cannot propagate"):
        read_import(tmp_path / "stations_2024-05.tle", None, ep)


@needs_external
def test_cdm_or_opm_is_not_an_import_format(tmp_path):
    shutil.copy(EXTERNAL / "orekit_ccsds" / "cdm" / "CDMExample1.xml", tmp_path)
    with pytest.raises(ImportFileError, match="a CCSDS CDM is not an import format"):
        read_import(tmp_path / "CDMExample1.xml", None, np.datetime64("2010-03-13T22:37:52", "ns"))


@needs_external
def test_omm_with_an_unknown_keyword_is_refused_naming_its_line(tmp_path):
    """Orekit's ``OMM-wrong-keyword.txt`` in ``[[imports]]``: one error naming the import, the file, line 9 and
    the keyword (the rule of every CCSDS reader; an import has no lenient mode)."""
    shutil.copy(EXTERNAL / "orekit_ccsds" / "odm" / "omm" / "OMM-wrong-keyword.txt", tmp_path)
    msg = one_error(scenario(tmp_path, "2007-03-05T12:00:00Z", '[[imports]]\nfile = "OMM-wrong-keyword.txt"\n'))
    assert "imports[0].file: OMM-wrong-keyword.txt:9: WRONG_KEYWORD: unknown OMM keyword" in msg
    assert "(read as OMM)" in msg
