"""Tests of sim.io.tle: TLE/3LE/OMM import, TEME states in SI, catalogue propagation, format errors.

The reference numbers are sgp4's own: the verification element sets ``SGP4-VER.TLE`` and their
official output ``tcppver.out`` (Vallado, Crawford, Hujsak & Kelso, "Revisiting Spacetrack Report #3",
AIAA 2006-6753), both shipped inside the ``sgp4`` package and read here with ``pkgutil``.
"""

from __future__ import annotations

import pkgutil
from pathlib import Path

import numpy as np
import pytest
import sgp4.io
from sgp4.api import Satrec, jday

from sim.core.time import gmst_rad
from sim.io.tle import (
    TLEFormatError,
    parse_omm_kvn,
    parse_omm_xml,
    parse_tle,
    propagate_catalogue,
    read_catalogue,
    tle_checksum,
)
from sim.kernels.rotations import equation_of_equinoxes_rad, teme_to_tod_matrix
from tests.tolerances import ONE_MM, ONE_MM_PER_S

ARCSEC = np.deg2rad(1.0 / 3600.0)
REF = Path(__file__).resolve().parents[1] / "reference" / "tle"

VER_LINES = pkgutil.get_data("sgp4", "SGP4-VER.TLE").decode("ascii").splitlines()
TCPPVER = pkgutil.get_data("sgp4", "tcppver.out").decode("ascii").replace("\r", "").splitlines()


def _ver_pairs() -> dict[str, tuple[str, str]]:
    """Satellite number -> (line 1, line 2) cut to 69 columns (the file appends start/stop/step)."""
    out = {}
    for k, line in enumerate(VER_LINES[:-1]):
        if line.startswith("1 ") and VER_LINES[k + 1].startswith("2 "):
            out[line[2:7].strip().lstrip("0")] = (line[:69], VER_LINES[k + 1][:69])
    return out


def _tcppver_blocks() -> dict[str, np.ndarray]:
    """Satellite number -> rows (tsince_min, x, y, z km, vx, vy, vz km/s)."""
    blocks: dict[str, list] = {}
    current = None
    for line in TCPPVER:
        fields = line.split()
        if len(fields) == 2 and fields[1] == "xx":
            current = fields[0]
            blocks[current] = []
        elif fields:
            blocks[current].append([float(v) for v in fields[:7]])
    return {k: np.array(v) for k, v in blocks.items()}


PAIRS = _ver_pairs()
VANGUARD = PAIRS["5"]


# ------------------------------------------------------------------------------------ reference output

@pytest.mark.parametrize("satnum", ["5", "4632", "6251", "8195", "9880", "11801", "14128", "20413",
                                    "22674", "23599", "28057", "28129", "29238", "88888"])
def test_reproduces_official_verification_output(satnum):
    """Our wrapper (epoch + seconds, m and m/s) reproduces tcppver.out to < 1 mm and < 1 mm/s."""
    rows = _tcppver_blocks()[satnum]
    cat = parse_tle("\n".join(PAIRS[satnum]), check_checksum=False)
    states = propagate_catalogue(cat, cat.epochs_utc[0], rows[:, 0] * 60.0)
    assert np.all(states.error_code == 0)
    x = states.state_teme_m_mps[0]
    assert np.max(np.abs(x[:, :3] - rows[:, 1:4] * 1e3)) < ONE_MM
    assert np.max(np.abs(x[:, 3:] - rows[:, 4:7] * 1e3)) < ONE_MM_PER_S


def test_matches_sgp4_called_directly_at_calendar_times():
    cat = parse_tle("\n".join(VANGUARD))
    epoch = np.datetime64("2000-06-28T03:04:05.678", "ns")
    t_s = np.array([0.0, 1.5, 3600.0, 86400.0 * 2.25])
    got = propagate_catalogue(cat, epoch, t_s).state_teme_m_mps[0]
    sat = Satrec.twoline2rv(*VANGUARD)
    for k, dt in enumerate(t_s):
        when = epoch + np.timedelta64(int(round(dt * 1e9)), "ns")
        y, mo, d = (int(v) for v in str(when)[:10].split("-"))
        hh, mm = int(str(when)[11:13]), int(str(when)[14:16])
        ss = float(str(when)[17:])
        jd, fr = jday(y, mo, d, hh, mm, ss)
        e, r, v = sat.sgp4(jd, fr)
        assert e == 0
        np.testing.assert_allclose(got[k, :3], np.array(r) * 1e3, atol=ONE_MM, rtol=0)
        np.testing.assert_allclose(got[k, 3:], np.array(v) * 1e3, atol=ONE_MM_PER_S, rtol=0)


def test_epoch_is_the_element_set_epoch():
    cat = parse_tle("\n".join(VANGUARD))
    # 2000 day 179.78495062 = 27 June 2000, 0.78495062 d = 18:50:19.733568
    assert cat.epochs_utc[0] == np.datetime64("2000-06-27T18:50:19.733568", "ns")
    assert cat.epochs_utc.dtype == np.dtype("datetime64[ns]")


# --------------------------------------------------------------------------------- catalogue screening

def test_catalogue_grid_shapes_and_error_rows():
    """Vanguard is fine; 28872 (perigee below the surface) decays after ~55 min: error code 6 and NaN
    rows for it only, never an exception."""
    text = "\n".join(["VANGUARD 1", *VANGUARD, "DECAYING", *PAIRS["28872"]])
    cat = parse_tle(text, check_checksum=False)
    t_s = np.arange(0.0, 120 * 60.0 + 1, 300.0)
    states = cat.states_teme(cat.epochs_utc[1], t_s)
    assert states.state_teme_m_mps.shape == (2, t_s.size, 6)
    assert states.error_code.shape == (2, t_s.size)
    assert np.all(states.error_code[0] == 0) and np.all(np.isfinite(states.state_teme_m_mps[0]))
    bad = states.error_code[1] != 0
    assert bad.any() and not bad[0]
    assert set(states.error_code[1][bad].tolist()) == {6}
    assert np.all(np.isnan(states.state_teme_m_mps[1][bad]))
    assert np.all(np.isfinite(states.state_teme_m_mps[1][~bad]))


def test_chunked_propagation_equals_one_call():
    sats = [PAIRS[k] for k in ("5", "6251", "8195", "9880", "14128")]
    cat = parse_tle("\n".join(line for pair in sats for line in pair), check_checksum=False)
    t = np.linspace(0, 7200, 7)
    a = propagate_catalogue(cat, "2006-06-26T00:00:00Z", t)
    b = propagate_catalogue(cat, "2006-06-26T00:00:00Z", t, chunk=2)
    np.testing.assert_array_equal(a.state_teme_m_mps, b.state_teme_m_mps)
    np.testing.assert_array_equal(a.error_code, b.error_code)


# ----------------------------------------------------------------------------------------- formats

def test_three_line_file_with_names(tmp_path):
    cat = read_catalogue(REF / "two_objects.3le")
    assert cat.names == ("VANGUARD 1", "DELTA 1 DEB")
    assert cat.norad_ids == ("00005", "06251")
    assert cat.intl_designators == ("58002B", "62025E")
    assert cat.source == "two_objects.3le"


@pytest.mark.parametrize("name", ["two_objects.omm.kvn", "two_objects.omm.xml"])
def test_omm_matches_tle(name):
    tle = read_catalogue(REF / "two_objects.3le")
    omm = read_catalogue(REF / name)
    assert omm.names == tle.names
    assert omm.norad_ids == ("5", "6251")
    assert omm.intl_designators == ("1958-002B", "1962-025E")
    # sgp4init takes the epoch as float days since 1949-12-31: ~0.3 us resolution
    assert np.all(np.abs((omm.epochs_utc - tle.epochs_utc) / np.timedelta64(1, "ns")) < 1000)
    t = np.linspace(-3600.0, 2 * 86400.0, 9)
    a = propagate_catalogue(tle, tle.epochs_utc[0], t).state_teme_m_mps
    b = propagate_catalogue(omm, tle.epochs_utc[0], t).state_teme_m_mps
    np.testing.assert_allclose(b[..., :3], a[..., :3], atol=ONE_MM, rtol=0)
    np.testing.assert_allclose(b[..., 3:], a[..., 3:], atol=ONE_MM_PER_S, rtol=0)


def test_omm_errors_name_line_and_field():
    text = (REF / "two_objects.omm.kvn").read_text()
    broken = text.replace("INCLINATION = 58.0579 [deg]", "INCLINATION = 58.05.79 [deg]")
    lineno = broken.splitlines().index("INCLINATION = 58.05.79 [deg]") + 1
    with pytest.raises(TLEFormatError, match=rf"omm.kvn:{lineno}: INCLINATION: cannot parse"):
        parse_omm_kvn(broken, "omm.kvn")
    missing = "\n".join(ln for ln in text.splitlines() if not ln.startswith("MEAN_MOTION ="))
    with pytest.raises(TLEFormatError, match="MEAN_MOTION: required OMM field is missing"):
        parse_omm_kvn(missing, "omm.kvn")
    with pytest.raises(TLEFormatError, match="REF_FRAME"):
        parse_omm_kvn(text.replace("REF_FRAME = TEME", "REF_FRAME = GCRF"), "omm.kvn")
    with pytest.raises(TLEFormatError, match="XML"):
        parse_omm_xml("<ndm><omm>", "bad.xml")


# ------------------------------------------------------------------------------------ malformed TLEs

def test_checksum_agrees_with_sgp4():
    for l1, l2 in PAIRS.values():
        for line in (l1, l2):
            assert tle_checksum(line) == int(sgp4.io.compute_checksum(line))


def _write(tmp_path, lines):
    p = tmp_path / "cat.tle"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_bad_checksum_names_file_line_and_field(tmp_path):
    l1, l2 = VANGUARD
    bad2 = l2[:68] + str((int(l2[68]) + 1) % 10)
    path = _write(tmp_path, ["VANGUARD 1", l1, bad2])
    with pytest.raises(TLEFormatError, match=r"cat.tle:3: TLE line 2 checksum \(column 69\): expected 7, got 8") as ex:
        read_catalogue(path)
    assert ex.value.line == 3 and ex.value.source == "cat.tle"
    assert len(read_catalogue(path, check_checksum=False)) == 1


@pytest.mark.parametrize("which, col, char, field", [
    (2, 11, "X", "inclination"),
    (2, 30, "a", "eccentricity"),
    (2, 55, "?", "mean motion"),
    (1, 25, "x", "epoch day"),
    (1, 60, "Q", "BSTAR"),
])
def test_bad_field_is_named(tmp_path, which, col, char, field):
    lines = list(VANGUARD)
    ln = lines[which - 1]
    ln = ln[:col - 1] + char + ln[col:]
    lines[which - 1] = ln[:68] + str(tle_checksum(ln))
    with pytest.raises(TLEFormatError, match=rf"cat.tle:{which}: TLE line {which} {field}"):
        read_catalogue(_write(tmp_path, lines))


def test_structural_errors(tmp_path):
    l1, l2 = VANGUARD
    with pytest.raises(TLEFormatError, match="line 1 is not followed by line 2"):
        parse_tle(l1, "x.tle")
    with pytest.raises(TLEFormatError, match="x.tle:1: TLE line 2: found line 2 without"):
        parse_tle(l2, "x.tle")
    with pytest.raises(TLEFormatError, match="expected line 1 after the name line"):
        parse_tle("NAME\nOTHER\n" + l1 + "\n" + l2, "x.tle")
    other = l2[:2] + "00006" + l2[7:68]
    with pytest.raises(TLEFormatError, match="x.tle:2: TLE line 2 satellite number"):
        parse_tle(l1 + "\n" + other + str(tle_checksum(other)), "x.tle")
    with pytest.raises(TLEFormatError, match="x.tle:2: TLE line 2 length"):
        parse_tle(l1 + "\n" + l2[:60], "x.tle")
    with pytest.raises(TLEFormatError, match="TLE line 2 length"):
        parse_tle(l1 + "\n" + l2 + " extra", "x.tle")


def test_comments_blank_lines_and_space_track_names():
    text = "# catalogue\n\n0 VANGUARD 1\n" + "\n".join(VANGUARD) + "\n\n"
    cat = parse_tle(text)
    assert cat.names == ("VANGUARD 1",) and len(cat) == 1


# --------------------------------------------------------------------------------------------- frames

def test_equation_of_equinoxes_against_meeus():
    """Meeus, *Astronomical Algorithms*, 2nd ed., examples 12.b/22.a: 1987 April 10, 0h UT,
    mean sidereal time 13h10m46.3668s, apparent 13h10m46.1351s, i.e. Eq = -0.2317 s = -3.4755"."""
    eq = equation_of_equinoxes_rad(np.datetime64("1987-04-10T00:00:00", "ns"))
    assert abs(eq / ARCSEC - (-0.2317 * 15.0)) < 0.3


def test_teme_to_tod_rotation():
    ep = np.datetime64("2026-01-01T00:00:00", "ns")
    t = np.array([0.0, 86400.0 * 100])
    m = teme_to_tod_matrix(ep, t)
    assert m.shape == (2, 3, 3)
    np.testing.assert_allclose(m @ np.swapaxes(m, 1, 2), np.broadcast_to(np.eye(3), (2, 3, 3)), atol=1e-15)
    # GAST = GMST + Eq: the TOD x-axis seen from TEME is rotated by -Eq, so a vector at right
    # ascension GMST in TEME sits at GMST + Eq in TOD
    g = gmst_rad(ep, t)
    v = np.stack([np.cos(g), np.sin(g), np.zeros(2)], axis=1)
    w = np.einsum("nij,nj->ni", m, v)
    ra = np.arctan2(w[:, 1], w[:, 0])
    np.testing.assert_allclose(np.mod(ra - g + np.pi, 2 * np.pi) - np.pi, equation_of_equinoxes_rad(ep, t),
                               atol=1e-15)
    assert np.all(np.abs(equation_of_equinoxes_rad(ep, t)) < 1.2 * 15 * ARCSEC)


EXTERNAL = Path(__file__).resolve().parents[3] / "shared" / "reference" / "external"


@pytest.mark.skipif(not EXTERNAL.is_dir(), reason="shared/reference/external not beside the clone")
@pytest.mark.parametrize("name", ["OMMExample1.txt", "OMMExample2.xml", "OMM-with-units.xml"])
def test_omm_day_of_year_epoch_is_read_as_by_every_ccsds_message(name):
    """The standard's GOES 9 OMM (``EPOCH = 2007-064T10:34:41.4264``, day of year), KVN and XML, is read through
    the one CCSDS time parser: 2007-03-05T10:34:41.4264 UTC (to the microsecond of sgp4's day count)."""
    from sim.io.tle import read_catalogue

    cat = read_catalogue(EXTERNAL / "orekit_ccsds" / "odm" / "omm" / name)
    assert cat.names[0].replace("-", " ") == "GOES 9" and cat.norad_ids == ("23581",)
    err_ns = abs(int((cat.epochs_utc[0] - np.datetime64("2007-03-05T10:34:41.4264", "ns")).astype(np.int64)))
    assert err_ns < 1000
