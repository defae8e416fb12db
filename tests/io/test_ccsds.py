"""Tests for sim.io.ccsds: CDM (CCSDS 508.0-B-1), OEM and OPM (CCSDS 502.0-B-2) in KVN.

Hand-written messages follow the layout of the standards' examples; the CDM round trips rebuild every
CDM-derived conjunction of ``tests/reference/pc_cases.json`` (NASA CARA test CDMs) and check that the
Pc of the re-read message still matches CARA's value.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sim.conjunction.pc import cov_rtn_to_eci, probability_of_collision
from sim.io.ccsds import (
    CcsdsFormatError,
    Cdm,
    CdmObject,
    Oem,
    OemCovariance,
    OemSegment,
    Opm,
    OpmManeuver,
    check_omm,
    format_ccsds_time,
    format_cdm,
    opm_maneuvers_from_plan,
    parse_ccsds_time,
    parse_oem,
    parse_opm,
    read_cdm,
    read_oem,
    read_opm,
    write_cdm,
    write_oem,
    write_opm,
)
from tests.helpers import PC_CASES
from tests.tolerances import ONE_UM

#: Round trip km <-> m of a double: at most an ulp or two of the SI value.
REL_ULP = 4e-16


def ns(text):
    return np.datetime64(text, "ns")


# ------------------------------------------------------------------ time

def test_parse_ccsds_time_forms():
    assert parse_ccsds_time("2021-03-15T21:29:55.881") == ns("2021-03-15T21:29:55.881")
    assert parse_ccsds_time("2017-033T23:14:54.330") == ns("2017-02-02T23:14:54.330")  # day of year
    assert parse_ccsds_time("2016-366T00:00:00Z") == ns("2016-12-31T00:00:00")
    assert parse_ccsds_time("2023-07-05T14:13:59.004000") == ns("2023-07-05T14:13:59.004")
    assert parse_ccsds_time("2000-01-01T00:00:00.1234567894") == ns("2000-01-01T00:00:00.123456789")
    assert parse_ccsds_time("  2000-01-01T00:00:00  ") == ns("2000-01-01T00:00:00")
    for bad in ("2021-02-30T00:00:00", "2021-13-01T00:00:00", "2021-01-01 00:00:00", "2015-366T00:00:00",
                "2016-12-31T23:59:60", "2021-01-01T24:00:00", "yesterday"):
        with pytest.raises(ValueError):
            parse_ccsds_time(bad)


def test_format_ccsds_time_rounds():
    t = ns("2021-03-15T21:29:55.8814996")
    assert format_ccsds_time(t, 3) == "2021-03-15T21:29:55.881"
    assert format_ccsds_time(t, 6) == "2021-03-15T21:29:55.881500"
    assert format_ccsds_time(ns("2021-12-31T23:59:59.9996"), 3) == "2022-01-01T00:00:00.000"
    assert format_ccsds_time(t, 0) == "2021-03-15T21:29:56"
    assert parse_ccsds_time(format_ccsds_time(t, 9)) == t


# ------------------------------------------------------------------ CDM

HBR_CASE = next(c for c in PC_CASES if c["id"].startswith("cara_cdm_000020580_conj_000022015"))
CDM_CASES = [c for c in PC_CASES if "cov1_rtn" in c and "tca_utc" in c and c["frame"].startswith("EME2000")]


def _kvn_cov(c):
    labels = ("R", "T", "N", "RDOT", "TDOT", "NDOT")
    units = ("m**2", "m**2/s", "m**2/s**2")
    return "\n".join(f"C{labels[i]}_{labels[j]:<10} = {c[i][j]!r} [{units[(i >= 3) + (j >= 3)]}]"
                     for i in range(6) for j in range(i + 1))


def hand_written_cdm(case=HBR_CASE) -> str:
    """A CDM laid out like CCSDS 508.0-B-1 annex examples (and CARA's test CDMs), mixed spacing."""
    r1, v1, r2, v2 = ([float(x) / 1000 for x in case[k]] for k in ("r1", "v1", "r2", "v2"))
    return f"""CCSDS_CDM_VERS                 = 1.0
COMMENT written by hand for the keepsim tests
CREATION_DATE                  = 2021-03-13T06:51:23.000
ORIGINATOR                     = CARA
MESSAGE_FOR                    = HST
MESSAGE_ID                     = 000020580_conj_000022015_20210315_212955_20210313_065123
COMMENT SCREENING_OPTION = Covariance
TCA                            = {case["tca_utc"]}
MISS_DISTANCE                  = 1275 [m]
RELATIVE_SPEED                 = 2925 [m/s]
RELATIVE_POSITION_R            = 5.9 [m]
RELATIVE_POSITION_T            = 1249.4 [m]
RELATIVE_POSITION_N            = -252.1 [m]
RELATIVE_VELOCITY_R            = 12.1 [m/s]
RELATIVE_VELOCITY_T            = -579.6 [m/s]
RELATIVE_VELOCITY_N            = -2866.9 [m/s]
START_SCREEN_PERIOD            = 2021-03-13T00:00:00.000
SCREEN_VOLUME_FRAME            = RTN
COLLISION_PROBABILITY          = 6.115e-04
COLLISION_PROBABILITY_METHOD   = FOSTER-1992
COMMENT HBR = {case["hbr"]:g} [m]
OBJECT                         = OBJECT1
OBJECT_DESIGNATOR              = 000020580
CATALOG_NAME                   = SATCAT
OBJECT_NAME                    = HST
INTERNATIONAL_DESIGNATOR       = 1990-037B
EPHEMERIS_NAME                 = NONE
COVARIANCE_METHOD              = CALCULATED
MANEUVERABLE                   = N/A
REF_FRAME                      = EME2000
GRAVITY_MODEL                  = EGM-96: 36D 36O
COMMENT COVARIANCE_SCALE_FACTOR = 1.000
RECOMMENDED_OD_SPAN            = 7.16 [d]
OBS_USED                       = 236
X                              = {r1[0]!r} [km]
Y                              = {r1[1]!r} [km]
Z                              = {r1[2]!r} [km]
X_DOT                          = {v1[0]!r} [km/s]
Y_DOT                          = {v1[1]!r} [km/s]
Z_DOT                          = {v1[2]!r} [km/s]
{_kvn_cov(case["cov1_rtn"])}
OBJECT                         =OBJECT2
OBJECT_DESIGNATOR              =000022015
CATALOG_NAME                   =SATCAT
OBJECT_NAME                    =DELTA 2 R/B(1)
INTERNATIONAL_DESIGNATOR       =1992-039B
EPHEMERIS_NAME                 =NONE
COVARIANCE_METHOD              =CALCULATED
MANEUVERABLE                   =N/A
REF_FRAME                      =EME2000
COMMENT =OD parameters
X                              ={r2[0]!r}   [km]
Y                              ={r2[1]!r}   [km]
Z                              ={r2[2]!r}   [km]
X_DOT                          ={v2[0]!r}   [km/s]
Y_DOT                          ={v2[1]!r}   [km/s]
Z_DOT                          ={v2[2]!r}   [km/s]
{_kvn_cov(case["cov2_rtn"])}
CDRG_R                         =0   [m**3/kg]
"""


def cdm_pc(cdm: Cdm, hbr_m: float) -> float:
    o, p = cdm.object1, cdm.object2
    return float(probability_of_collision(o.r_m, o.v_mps, cov_rtn_to_eci(o.cov_rtn, o.r_m, o.v_mps),
                                          p.r_m, p.v_mps, cov_rtn_to_eci(p.cov_rtn, p.r_m, p.v_mps), hbr_m).pc)


def test_read_hand_written_cdm(tmp_path):
    path = tmp_path / "conj.cdm"
    path.write_text(hand_written_cdm())
    cdm = read_cdm(path)
    assert cdm.tca == ns(HBR_CASE["tca_utc"]) and cdm.creation_date == ns("2021-03-13T06:51:23")
    assert cdm.originator == "CARA" and cdm.message_for == "HST" and cdm.version == "1.0"
    assert cdm.miss_distance_m == 1275.0 and cdm.relative_speed_mps == 2925.0
    np.testing.assert_array_equal(cdm.relative_position_rtn_m, [5.9, 1249.4, -252.1])
    np.testing.assert_array_equal(cdm.relative_velocity_rtn_mps, [12.1, -579.6, -2866.9])
    assert cdm.collision_probability == 6.115e-4 and cdm.collision_probability_method == "FOSTER-1992"
    assert cdm.hbr_m == HBR_CASE["hbr"] and cdm.comments[-1] == "SCREENING_OPTION = Covariance"
    assert cdm.relative == {"START_SCREEN_PERIOD": "2021-03-13T00:00:00.000", "SCREEN_VOLUME_FRAME": "RTN"}
    o1, o2 = cdm.object1, cdm.object2
    assert (o1.object_designator, o1.object_name, o1.international_designator) == ("000020580", "HST", "1990-037B")
    assert o2.object_name == "DELTA 2 R/B(1)" and o2.comments == ("OD parameters",)
    assert o1.metadata == {"GRAVITY_MODEL": "EGM-96: 36D 36O"}
    assert o1.data == {"RECOMMENDED_OD_SPAN": "7.16 [d]", "OBS_USED": "236"}
    assert o2.data == {"CDRG_R": "0 [m**3/kg]"}
    np.testing.assert_allclose(o1.r_m, HBR_CASE["r1"], rtol=REL_ULP)
    np.testing.assert_allclose(o2.v_mps, HBR_CASE["v2"], rtol=REL_ULP)
    np.testing.assert_array_equal(o1.cov_rtn, HBR_CASE["cov1_rtn"])
    np.testing.assert_array_equal(o2.cov_rtn, o2.cov_rtn.T)
    exp = HBR_CASE["expected"]["pc2d_noadj"]
    assert cdm_pc(cdm, cdm.hbr_m) == pytest.approx(exp["value"], rel=exp["rel_tol"])


@pytest.mark.parametrize("case", CDM_CASES, ids=[c["id"] for c in CDM_CASES])
def test_cdm_round_trip_keeps_states_and_pc(case, tmp_path):
    objs = [CdmObject(f"{k}", f"OBJ {k}", np.array(case[f"r{k}"]), np.array(case[f"v{k}"]),
                      np.array(case[f"cov{k}_rtn"]), data={"OBS_USED": "12"}) for k in (1, 2)]
    cdm = Cdm(parse_ccsds_time(case["tca_utc"]), float(np.linalg.norm(np.subtract(case["r1"], case["r2"]))),
              objs[0], objs[1], creation_date=ns("2024-01-01T00:00:00"), hbr_m=case["hbr"],
              relative_position_rtn_m=np.array([1.5, -2.0, 3.25]), collision_probability=1e-4)
    path = tmp_path / "rt.cdm"
    write_cdm(path, cdm)
    back = read_cdm(path)
    assert back.tca == cdm.tca and back.hbr_m == cdm.hbr_m and back.miss_distance_m == pytest.approx(
        cdm.miss_distance_m, abs=ONE_UM)
    np.testing.assert_array_equal(back.relative_position_rtn_m, cdm.relative_position_rtn_m)
    for a, b in zip((back.object1, back.object2), objs, strict=True):
        np.testing.assert_allclose(a.r_m, b.r_m, rtol=REL_ULP)
        np.testing.assert_allclose(a.v_mps, b.v_mps, rtol=REL_ULP)
        np.testing.assert_array_equal(a.cov_rtn, b.cov_rtn)
        assert (a.object_name, a.data) == (b.object_name, b.data)
    assert format_cdm(back) == format_cdm(cdm)  # second round trip is the identity on the text
    exp = case["expected"].get("pc2d_noadj") or case["expected"].get("pc2d_foster_circle")
    if exp is not None and exp["value"]:
        assert within_tol(cdm_pc(back, case["hbr"]), exp)


def within_tol(value, exp):
    if exp.get("rel_tol"):
        return abs(value - exp["value"]) <= exp["rel_tol"] * abs(exp["value"])
    return abs(value - exp["value"]) <= exp["abs_tol"]


@pytest.mark.parametrize(("edit", "message"), [
    (lambda t: t.replace("X                              = ", "X                              = x", 1),
     r"conj.cdm:\d+: X: expected a number"),
    (lambda t: t.replace("[km]", "[m]", 1), r"conj.cdm:\d+: X: unit must be \[km\], got \[m\]"),
    (lambda t: "\n".join(ln for ln in t.splitlines() if not ln.startswith("CN_N")),
     r"conj.cdm:\d+: CN_N: missing mandatory keyword in the OBJECT1 section"),
    (lambda t: t.replace("TCA                            = 2021-03-15", "TCA = 2021-02-30", 1),
     r"conj.cdm:8: TCA: invalid calendar date"),
    (lambda t: t.replace("OBJECT                         =OBJECT2", "OBJECT = OBJECT3"),
     r"conj.cdm:22: OBJECT: expected exactly two object sections"),
    (lambda t: t.replace("OBS_USED                       = 236", "OBS_USED = 236\nOBS_USED = 237"),
     r"conj.cdm:\d+: OBS_USED: repeated in OBJECT1"),
    (lambda t: t.replace("COMMENT HBR", "this line is not KVN\nCOMMENT HBR"), r"conj.cdm:21: expected 'KEYWORD"),
    (lambda t: "\n".join(t.splitlines()[1:]), r"conj.cdm:1: CCSDS_CDM_VERS: must be the first keyword"),
])
def test_cdm_errors_name_file_and_line(tmp_path, edit, message):
    path = tmp_path / "conj.cdm"
    path.write_text(edit(hand_written_cdm()))
    with pytest.raises(CcsdsFormatError, match=message):
        read_cdm(path)


def test_unreadable_file_is_a_format_error(tmp_path):
    with pytest.raises(ValueError, match="missing.cdm: cannot read"):
        read_cdm(tmp_path / "missing.cdm")


# ------------------------------------------------------------------ OEM

HAND_OEM = """CCSDS_OEM_VERS = 2.0
COMMENT hand-written example
CREATION_DATE = 2026-01-01T00:00:00
ORIGINATOR = KEEPSIM TESTS

META_START
OBJECT_NAME = SAT-A
OBJECT_ID = 2026-001A
CENTER_NAME = EARTH
REF_FRAME = EME2000
TIME_SYSTEM = UTC
START_TIME = 2026-001T00:00:00
USEABLE_START_TIME = 2026-01-01T00:00:00
STOP_TIME = 2026-01-01T00:02:00.000
INTERPOLATION = HERMITE
INTERPOLATION_DEGREE = 5
META_STOP

COMMENT state vectors
2026-01-01T00:00:00.000 6878.137 0.0 0.0 0.0 7.612607 0.0
2026-01-01T00:01:00.000 6871.9 456.3 12.5 -0.2082 7.6058 0.2079
2026-01-01T00:02:00 6853.2 911.8 25.0 -0.4159 7.5853 0.4153

COVARIANCE_START
EPOCH = 2026-01-01T00:00:00
COV_REF_FRAME = RTN
1.0e-6
0.0 4.0e-6
0.0 0.0 1.0e-6
0.0 0.0 0.0 1.0e-12
0.0 0.0 0.0 0.0 1.0e-12
0.0 0.0 0.0 0.0 0.0 1.0e-12
COVARIANCE_STOP

META_START
OBJECT_NAME = SAT-B
OBJECT_ID = 2026-001B
CENTER_NAME = EARTH
REF_FRAME = GCRF
TIME_SYSTEM = UTC
START_TIME = 2026-01-01T00:00:00
STOP_TIME = 2026-01-01T00:00:30
META_STOP
2026-01-01T00:00:00 7000 0 0 0 7.5 0 0.0 0.0 0.0
2026-01-01T00:00:30 6999.9 225 0 -0.24 7.49 0 -0.008 0.0 0.0
"""


def test_read_hand_written_oem():
    oem = parse_oem(HAND_OEM, "hand.oem")
    assert oem.originator == "KEEPSIM TESTS" and oem.comments == ("hand-written example",)
    a, b = oem.segments
    assert (a.object_name, a.object_id, a.ref_frame, a.center_name) == ("SAT-A", "2026-001A", "EME2000", "EARTH")
    assert a.interpolation == "HERMITE" and a.interpolation_degree == 5 and a.comments == ("state vectors",)
    assert a.metadata == {"USEABLE_START_TIME": "2026-01-01T00:00:00"}
    assert a.epoch == ns("2026-01-01") and a.t_ns.tolist() == [0, 60_000_000_000, 120_000_000_000]
    np.testing.assert_allclose(a.r_eci_m[1], [6871.9e3, 456.3e3, 12.5e3], rtol=REL_ULP)
    np.testing.assert_allclose(a.v_eci_mps[0], [0.0, 7612.607, 0.0], rtol=REL_ULP)
    assert a.a_eci_mps2 is None and b.a_eci_mps2.shape == (2, 3) and b.a_eci_mps2[1, 0] == pytest.approx(-8.0)
    (cov,) = a.covariances
    assert cov.ref_frame == "RTN" and cov.epoch == ns("2026-01-01")
    np.testing.assert_allclose(np.diag(cov.cov_m2), [1.0, 4.0, 1.0, 1e-6, 1e-6, 1e-6], rtol=1e-15)
    assert b.ref_frame == "GCRF" and b.times[-1] == ns("2026-01-01T00:00:30")


def test_oem_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    epoch = ns("2026-03-01T12:00:00")
    segs = []
    for k in range(2):
        t_ns = np.arange(5, dtype=np.int64) * 60_000_000_000 + 1_000 * k  # microsecond grid
        segs.append(OemSegment(f"SAT-{k}", f"2026-00{k}A", epoch, t_ns, rng.normal(7e6, 1e5, (5, 3)),
                               rng.normal(0, 5e3, (5, 3)), ref_frame="GCRF" if k else "EME2000",
                               covariances=(OemCovariance(epoch, np.diag([1.0, 2, 3, 4, 5, 6]) * 1e-3, "RTN"),)
                               if k else ()))
    path = tmp_path / "fleet.oem"
    write_oem(path, segs, creation_date=ns("2026-03-01"))
    back = read_oem(path)
    assert isinstance(back, Oem) and len(back.segments) == 2
    for a, b in zip(back.segments, segs, strict=True):
        assert (a.object_name, a.object_id, a.ref_frame) == (b.object_name, b.object_id, b.ref_frame)
        np.testing.assert_array_equal(a.times, b.times)
        np.testing.assert_allclose(a.r_eci_m, b.r_eci_m, rtol=REL_ULP)
        np.testing.assert_allclose(a.v_eci_mps, b.v_eci_mps, rtol=REL_ULP, atol=1e-12)
    np.testing.assert_allclose(back.segments[1].covariances[0].cov_m2, segs[1].covariances[0].cov_m2, rtol=1e-15)
    text = path.read_text()
    assert all(f"{k:<36} = {v}" in text for k, v in (("CENTER_NAME", "EARTH"), ("TIME_SYSTEM", "UTC")))
    assert repr(float(segs[0].r_eci_m[0, 0] / 1000)) in text  # km in the file
    write_oem(path, back)
    assert read_oem(path).segments[0].t_ns.tolist() == segs[0].t_ns.tolist()


def test_oem_segment_mixing_lines_with_and_without_accelerations_is_read_without_them():
    """CCSDS 502.0-B-2/-B-3 sec. 5.2.4: the acceleration is optional per data line. A segment mixing both is read
    (positions and velocities of every line) with its accelerations unavailable, as Orekit reads it
    (``tests/io/test_ccsds_roundtrip.py`` parses the same text with Orekit); all lines with one keep them."""
    mixed = HAND_OEM.replace("2026-01-01T00:00:30 6999.9 225 0 -0.24 7.49 0 -0.008 0.0 0.0",
                             "2026-01-01T00:00:30 6999.9 225 0 -0.24 7.49 0")
    a, b = parse_oem(mixed, "mixed.oem").segments
    assert b.a_eci_mps2 is None and b.r_eci_m.shape == b.v_eci_mps.shape == (2, 3)
    np.testing.assert_allclose(b.r_eci_m[1], [6999.9e3, 225e3, 0.0], rtol=REL_ULP)
    np.testing.assert_allclose(b.v_eci_mps[0], [0.0, 7500.0, 0.0], rtol=REL_ULP)
    assert parse_oem(HAND_OEM).segments[1].a_eci_mps2.shape == (2, 3)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda t: t.replace("TIME_SYSTEM = UTC", "TIME_SYSTEM = TAI", 1), r"hand.oem:11: TIME_SYSTEM: only UTC"),
    (lambda t: t.replace("2026-01-01T00:02:00 6853.2", "2026-01-01T00:00:30 6853.2"),
     r"hand.oem:22: epochs must increase"),
    (lambda t: t.replace(" 0.2079", ""), r"hand.oem:21: ephemeris line needs 7 or 10 fields, got 6"),
    (lambda t: t.replace("456.3", "4x6.3"), r"hand.oem:21: bad ephemeris line"),
    (lambda t: t.replace("STOP_TIME = 2026-01-01T00:02:00.000", "STOP_TIME = 2026-01-01T00:01:30"),
     r"hand.oem:22: epoch 2026-01-01T00:02:00 outside START_TIME..STOP_TIME"),
    (lambda t: t.replace("META_STOP\n\nCOMMENT state", "\nCOMMENT state", 1), r"hand.oem:\d+: .*"),
    (lambda t: t.replace("OBJECT_ID = 2026-001A\n", ""), r"hand.oem:6: OBJECT_ID: missing mandatory keyword"),
    (lambda t: t.replace("0.0 4.0e-6", "0.0"), r"hand.oem:\d+: covariance row 2 needs 2 finite numbers"),
])
def test_oem_errors_name_file_and_line(edit, message):
    with pytest.raises(CcsdsFormatError, match=message):
        parse_oem(edit(HAND_OEM), "hand.oem")


def test_oem_writer_rejects_bad_segments(tmp_path):
    seg = OemSegment("S", "X", ns("2026-01-01"), np.array([0, 0]), np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="t_ns must increase"):
        write_oem(tmp_path / "bad.oem", [seg])


# ------------------------------------------------------------------ OPM

HAND_OPM = """CCSDS_OPM_VERS = 2.0
CREATION_DATE = 2026-01-01T00:00:00
ORIGINATOR = KEEPSIM TESTS
COMMENT hand-written avoidance plan
OBJECT_NAME = SAT-A
OBJECT_ID = 2026-001A
CENTER_NAME = EARTH
REF_FRAME = EME2000
TIME_SYSTEM = UTC
EPOCH = 2026-01-01T00:00:00.000
X = 6878.137 [km]
Y = 0.0 [km]
Z = 0.0 [km]
X_DOT = 0.0 [km/s]
Y_DOT = 7.612607 [km/s]
Z_DOT = 0.0 [km/s]
SEMI_MAJOR_AXIS = 6878.137 [km]
ECCENTRICITY = 0.0
MASS = 150.0 [kg]
SOLAR_RAD_AREA = 1.2 [m**2]
SOLAR_RAD_COEFF = 1.3
DRAG_AREA = 1.5 [m**2]
DRAG_COEFF = 2.2

COMMENT first burn, along-track
MAN_EPOCH_IGNITION = 2026-01-01T01:00:00.000
MAN_DURATION = 0.0 [s]
MAN_DELTA_MASS = -0.005 [kg]
MAN_REF_FRAME = RTN
MAN_DV_1 = 0.0 [km/s]
MAN_DV_2 = 1.5e-4 [km/s]
MAN_DV_3 = 0.0 [km/s]

MAN_EPOCH_IGNITION = 2026-001T01:47:00
MAN_DURATION = 12.5 [s]
MAN_DELTA_MASS = -0.004 [kg]
MAN_REF_FRAME = RTN
MAN_DV_1 = -1.0e-5 [km/s]
MAN_DV_2 = -1.5e-4 [km/s]
MAN_DV_3 = 2.0e-5 [km/s]
"""


def test_read_hand_written_opm():
    opm = parse_opm(HAND_OPM, "plan.opm")
    assert (opm.object_name, opm.object_id, opm.ref_frame) == ("SAT-A", "2026-001A", "EME2000")
    assert opm.epoch == ns("2026-01-01") and opm.mass_kg == 150.0
    assert opm.spacecraft == {"SOLAR_RAD_AREA": 1.2, "SOLAR_RAD_COEFF": 1.3, "DRAG_AREA": 1.5, "DRAG_COEFF": 2.2}
    assert opm.extra == {"SEMI_MAJOR_AXIS": "6878.137 [km]", "ECCENTRICITY": "0.0"}
    np.testing.assert_allclose(opm.r_eci_m, [6878137.0, 0, 0], rtol=REL_ULP)
    np.testing.assert_allclose(opm.v_eci_mps, [0, 7612.607, 0], rtol=REL_ULP)
    m1, m2 = opm.maneuvers
    assert m1.epoch_ignition == ns("2026-01-01T01:00:00") and m1.comments == ("first burn, along-track",)
    np.testing.assert_allclose(m1.dv_mps, [0.0, 0.15, 0.0], rtol=REL_ULP)
    np.testing.assert_allclose(m2.dv_mps, [-0.01, -0.15, 0.02], rtol=REL_ULP)
    assert (m2.duration_s, m2.delta_mass_kg, m2.ref_frame) == (12.5, -0.004, "RTN")
    assert m2.epoch_ignition == ns("2026-01-01T01:47:00")


def test_opm_plan_round_trip(tmp_path):
    epoch = ns("2026-05-01T00:00:00")
    mans = opm_maneuvers_from_plan(epoch, [3_600_000_000_000, 9_000_500_000_000],
                                   [[0.0, 0.12, 0.0], [0.001, -0.12, 0.003]], duration_s=[0.0, 30.0],
                                   delta_mass_kg=-0.01)
    opm = Opm("SAT-7", "2026-042C", epoch, np.array([6.9e6, 1.2e5, -3.0e4]), np.array([-10.0, 7.59e3, 1.1e2]),
              maneuvers=mans, mass_kg=210.5, spacecraft={"DRAG_AREA": 2.0, "DRAG_COEFF": 2.2},
              extra={"USER_DEFINED_POLICY": "avoidance"}, creation_date=epoch)
    path = tmp_path / "plan.opm"
    write_opm(path, opm)
    back = read_opm(path)
    np.testing.assert_allclose(back.r_eci_m, opm.r_eci_m, rtol=REL_ULP)
    np.testing.assert_allclose(back.v_eci_mps, opm.v_eci_mps, rtol=REL_ULP)
    assert back.mass_kg == 210.5 and back.spacecraft == opm.spacecraft and back.extra == opm.extra
    assert len(back.maneuvers) == 2
    for a, b in zip(back.maneuvers, mans, strict=True):
        assert a.epoch_ignition == b.epoch_ignition and a.ref_frame == "RTN"
        assert (a.duration_s, a.delta_mass_kg) == (b.duration_s, b.delta_mass_kg)
        np.testing.assert_allclose(a.dv_mps, b.dv_mps, rtol=1e-15, atol=1e-18)
    text = path.read_text()
    assert text.index("MAN_EPOCH_IGNITION") < text.index("USER_DEFINED_POLICY")  # section order of the standard
    assert "[km/s]" in text and "1.200000000000000e-04 [km/s]" in text


@pytest.mark.parametrize(("edit", "message"), [
    (lambda t: t.replace("MAN_DELTA_MASS = -0.005", "MAN_DELTA_MASS = 0.005"),
     r"plan.opm:28: MAN_DELTA_MASS: must be <= 0 kg"),
    (lambda t: t.replace("MAN_EPOCH_IGNITION = 2026-001T01:47:00\n", ""),
     r"plan.opm:\d+: MAN_DURATION: must follow its own MAN_EPOCH_IGNITION"),
    (lambda t: t.replace("MAN_DV_3 = 0.0 [km/s]\n", ""), r"plan.opm:26: MAN_DV_3: missing mandatory keyword"),
    (lambda t: t.replace("MAN_DV_2 = 1.5e-4 [km/s]", "MAN_DV_2 = 1.5e-4 [m/s]"),
     r"plan.opm:31: MAN_DV_2: unit must be \[km/s\]"),
    (lambda t: t.replace("TIME_SYSTEM = UTC", "TIME_SYSTEM = TDB"), r"plan.opm:9: TIME_SYSTEM: only UTC"),
    (lambda t: t.replace("Z_DOT = 0.0 [km/s]\n", ""), r"plan.opm:1: Z_DOT: missing mandatory keyword"),
    (lambda t: t + "DRAG_COEFF = 2.0\n", r"plan.opm:\d+: DRAG_COEFF: only MAN_\* keywords may follow"),
])
def test_opm_errors_name_file_and_line(edit, message):
    with pytest.raises(CcsdsFormatError, match=message):
        parse_opm(edit(HAND_OPM), "plan.opm")


def test_opm_writer_rejects_a_mass_gain(tmp_path):
    bad = OpmManeuver(ns("2026-01-01"), np.array([0.0, 1.0, 0.0]), delta_mass_kg=0.5)
    opm = Opm("S", "X", ns("2026-01-01"), np.ones(3), np.ones(3), maneuvers=(bad,))
    with pytest.raises(ValueError, match="delta_mass_kg <= 0"):
        write_opm(tmp_path / "bad.opm", opm)


# ------------------------------------------------------------------ files written by others (shared/reference)

EXTERNAL = Path(__file__).resolve().parents[3] / "shared" / "reference" / "external"
OREKIT_CCSDS = EXTERNAL / "orekit_ccsds"
needs_external = pytest.mark.skipif(not OREKIT_CCSDS.is_dir(), reason="shared/reference/external not beside the clone")


@needs_external
@pytest.mark.parametrize("stem", ["CDMExample1", "CDMExample_issue942", "CDMExample_issue988"])
def test_xml_cdm_reads_as_its_kvn_twin(stem):
    """Orekit's XML CDMs give the same message as the KVN files they were written from."""
    a, b = read_cdm(OREKIT_CCSDS / "cdm" / f"{stem}.txt"), read_cdm(OREKIT_CCSDS / "cdm" / f"{stem}.xml")
    assert a.tca == b.tca and a.miss_distance_m == b.miss_distance_m and a.creation_date == b.creation_date
    for o, p in ((a.object1, b.object1), (a.object2, b.object2)):
        assert o.object_designator == p.object_designator and o.ref_frame == p.ref_frame
        np.testing.assert_array_equal(o.r_m, p.r_m)
        np.testing.assert_array_equal(o.v_mps, p.v_mps)
        np.testing.assert_array_equal(o.cov_rtn, p.cov_rtn)


@needs_external
def test_xml_oem_and_opm_read_with_line_numbers():
    oem = read_oem(OREKIT_CCSDS / "odm" / "oem" / "OEMExample3.xml")
    seg = oem.segments[0]
    assert seg.object_name == "MARS GLOBAL SURVEYOR" and seg.interpolation_degree == 7 and len(seg.t_ns) >= 3
    assert seg.metadata["USEABLE_START_TIME"] == "1996-12-18T12:10:00.331"
    assert seg.r_eci_m[0, 0] == pytest.approx(2789.6e3) and seg.covariances
    xml, kvn = read_opm(OREKIT_CCSDS / "odm" / "opm" / "OPMExample3.xml"), read_opm(OREKIT_CCSDS / "odm" / "opm" /
                                                                                 "OPMExample3.txt")
    np.testing.assert_array_equal(xml.r_eci_m, kvn.r_eci_m)
    assert len(xml.maneuvers) == len(kvn.maneuvers)
    with pytest.raises(CcsdsFormatError, match=r"CDM-missing-object1-covariance-block.xml:\d+: CR_R: missing"):
        read_cdm(OREKIT_CCSDS / "cdm" / "CDM-missing-object1-covariance-block.xml")


@needs_external
def test_empty_xml_element_is_an_absent_keyword():
    """Orekit issue 1319: ``<COLLISION_PROBABILITY/>`` empty in XML is read as not given."""
    cdm = read_cdm(OREKIT_CCSDS / "cdm" / "CDMExample_issue1319.xml")
    assert cdm.collision_probability is None


@needs_external
def test_unknown_cdm_keyword_is_an_error_or_a_warning_when_lenient():
    """Orekit's ``CDM-wrong-key-word.txt`` (``WRONG_KEYWORD = 123``): Orekit refuses it, so does keepsim;
    ``strict=False`` (``--lenient``) reads it and says so."""
    path = OREKIT_CCSDS / "cdm" / "CDM-wrong-key-word.txt"
    with pytest.raises(CcsdsFormatError, match=r"CDM-wrong-key-word.txt:6: WRONG_KEYWORD: unknown CDM keyword"):
        read_cdm(path)
    cdm = read_cdm(path, strict=False)
    assert cdm.relative["WRONG_KEYWORD"] == "123" and len(cdm.warnings) == 1 and "WRONG_KEYWORD" in cdm.warnings[0]


@needs_external
def test_unknown_omm_keyword_is_an_error_naming_file_line_and_keyword():
    """Orekit's ``OMM-wrong-keyword.txt`` (``WRONG_KEYWORD = 123`` at line 9) and a hand-made XML OMM with a
    misspelt ``BSTAR`` are refused by every reader of OMMs (``screen --catalog`` and ``[[imports]]`` read them
    through :func:`sim.io.tle.read_catalogue` and the OMM parsers): the CDM's rule, without ``--lenient``, which
    no OMM caller has; ``strict=False`` of :func:`check_omm` gives the warning instead."""
    from sim.io.tle import parse_omm_xml, read_catalogue

    omm = OREKIT_CCSDS / "odm" / "omm"
    with pytest.raises(CcsdsFormatError, match=r"^OMM-wrong-keyword.txt:9: WRONG_KEYWORD: unknown OMM keyword "
                                               r"\(not in CCSDS 502.0-B-2/-B-3\)$"):
        read_catalogue(omm / "OMM-wrong-keyword.txt")
    xml = (omm / "OMMExample4.xml").read_text().replace("<BSTAR>-.47102E-5</BSTAR>", "<BSTARR>-.47102E-5</BSTARR>")
    line = next(k for k, ln in enumerate(xml.splitlines(), start=1) if "BSTARR" in ln)
    with pytest.raises(CcsdsFormatError, match=rf"^starlette.xml:{line}: BSTARR: unknown OMM keyword"):
        parse_omm_xml(xml, "starlette.xml")
    warned = check_omm((omm / "OMM-wrong-keyword.txt").read_text(), "w.omm", strict=False)
    assert warned == ("w.omm:9: WRONG_KEYWORD: unknown OMM keyword (not in CCSDS 502.0-B-2/-B-3); not interpreted",)


@needs_external
def test_every_valid_omm_of_orekit_has_only_standard_keywords():
    """OMM 2.0 and 3.0 keywords (Orekit's examples: covariance, spacecraft parameters, SGP4-XP's BTERM and AGOM,
    USER_DEFINED_*), in KVN and XML, are all known; an ``<ndm>`` of several OMMs is checked message by message."""
    files = [f for f in sorted((OREKIT_CCSDS / "odm" / "omm").iterdir()) if "wrong-keyword" not in f.name]
    assert len(files) >= 13
    for f in files:
        assert check_omm(f.read_text(), f.name) == ()
    one = (OREKIT_CCSDS / "odm" / "omm" / "OMMExample4.xml").read_text().split("\n", 1)[1]
    assert check_omm(f"<ndm>{one}{one.replace('MEAN_ANOMALY', 'MEAN_ANOMALIE')}</ndm>", "two.xml",
                     strict=False)[0].startswith("two.xml:")


@needs_external
def test_unknown_oem_or_opm_keyword_is_an_error_naming_file_line_and_keyword():
    """The same rule for the OEM and the OPM: Orekit's ``OEM-wrong-keyword.txt`` (line 19, META block) and
    ``OPM-wrong-keyword.txt`` (line 11; its TAI time system, which keepsim refuses first, made UTC)."""
    with pytest.raises(CcsdsFormatError, match=r"OEM-wrong-keyword.txt:19: WRONG_KEYWORD: unknown OEM keyword in "
                                               r"the META block \(not in CCSDS 502.0-B-2/-B-3\)$"):
        read_oem(OREKIT_CCSDS / "odm" / "oem" / "OEM-wrong-keyword.txt")
    opm = (OREKIT_CCSDS / "odm" / "opm" / "OPM-wrong-keyword.txt").read_text().replace("TAI", "UTC")
    with pytest.raises(CcsdsFormatError, match=r"^w.opm:11: WRONG_KEYWORD: unknown OPM keyword"):
        parse_opm(opm, "w.opm")
    with pytest.raises(CcsdsFormatError, match=r"^h.oem:4: ORIGINATR: unknown OEM keyword in the header"):
        parse_oem(HAND_OEM.replace("ORIGINATOR", "ORIGINATR", 1), "h.oem")


@needs_external
def test_every_valid_oem_and_opm_of_orekit_has_only_standard_keywords():
    """Orekit's OEM and OPM examples (USEABLE_START_TIME, REF_FRAME_EPOCH, Keplerian elements, covariance,
    USER_DEFINED_*): none is refused for a keyword (some are for their time system, as documented)."""
    files = [(read_oem, f) for f in sorted((OREKIT_CCSDS / "odm" / "oem").iterdir())]
    files += [(read_opm, f) for f in sorted((OREKIT_CCSDS / "odm" / "opm").iterdir())]
    assert len(files) > 50
    for read, f in files:
        try:
            read(f)
        except CcsdsFormatError as exc:
            assert "unknown O" not in str(exc) or "wrong-keyword" in f.name, str(exc)


@needs_external
def test_every_valid_cdm_of_orekit_and_cara_has_only_standard_keywords():
    """CDM 1.0 and 2.0 keywords (CARA's 87 files, Orekit's examples) are all known: strict reading refuses no
    valid file for its keywords (CARA's [m] relative velocities are refused for their unit, as by Orekit)."""
    files = sorted((EXTERNAL / "cara_cdms").glob("*.cdm")) + sorted((OREKIT_CCSDS / "cdm").glob("CDMExample*"))
    assert len(files) > 87
    for f in files:
        try:
            read_cdm(f)
        except CcsdsFormatError as exc:
            assert "unknown CDM keyword" not in str(exc), str(exc)


@needs_external
def test_keepsim_pc_of_cara_cdms_beside_their_own_value(capsys):
    """``keepsim pc --cdm``: every CARA CDM that gives a Pc and an HBR reproduces it to 0.05 %."""

    from sim.jobs.cli import main

    files = [f for f in sorted((EXTERNAL / "cara_cdms").glob("0*.cdm"))]
    assert main(["pc", "--cdm", *map(str, files)]) == 0
    docs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(docs) == len(files) == 53
    for d in docs:
        assert d["hbr_source"] == "COMMENT HBR" and d["cdm_pc"] is not None
        assert abs(d["pc_relative_difference"]) < 5e-4, d["file"]


@needs_external
def test_keepsim_pc_cdm_errors_are_one_line(capsys):
    from sim.jobs.cli import main

    assert main(["pc", "--cdm", str(OREKIT_CCSDS / "cdm" / "CDM-wrong-key-word.txt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "WRONG_KEYWORD" in err and "--lenient" in err
    assert main(["pc", "--cdm", str(OREKIT_CCSDS / "cdm" / "CDMExample1.xml")]) == 2
    assert "--hbr-m" in capsys.readouterr().err
    assert main(["pc", "--cdm", str(OREKIT_CCSDS / "cdm" / "CDMExample1.xml"), "--hbr-m", "20"]) == 0
    assert '"cdm_pc": ' in capsys.readouterr().out
    assert main(["pc"]) == 2 and "--cdm" in capsys.readouterr().err


def test_xml_with_entity_declarations_or_broken_markup_is_refused():
    """No entity expansion (a 'billion laughs' document stops at its DOCTYPE); broken XML names its line."""
    bomb = ('<?xml version="1.0"?>\n<!DOCTYPE oem [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;">]>\n'
            '<oem version="2.0"><header><ORIGINATOR>&b;</ORIGINATOR></header></oem>\n')
    with pytest.raises(CcsdsFormatError, match=r"bomb.xml:2: XML: entity declarations are not accepted"):
        parse_oem(bomb, "bomb.xml")
    with pytest.raises(CcsdsFormatError, match=r"bad.xml:3: XML: not well-formed"):
        parse_oem('<oem version="2.0">\n<header>\n</oem>\n', "bad.xml")
    with pytest.raises(CcsdsFormatError, match=r"x.xml:1: CCSDS_OEM_VERS: must be the first keyword"):
        parse_oem('<opm version="2.0"/>', "x.xml")  # an OPM where an OEM was asked for
    with pytest.raises(CcsdsFormatError, match=r"x.xml:1: foo: root element must be one of cdm, oem, opm, omm"):
        parse_oem('<foo version="2.0"/>', "x.xml")
