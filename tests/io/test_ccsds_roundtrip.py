"""Every CCSDS file keepsim writes, read by independent parsers: Orekit 13 (``orekit-jpype``) and ``ccsds-ndm``.

- OEM: Orekit's ephemeris built from keepsim's OEM (its own Hermite interpolation on INTERPOLATION_DEGREE + 1
  nodes, across the segments that meet at the burns) matches the run's own states *between nodes* to
  ``OEM_TOLERANCE_M`` (the export's stated tolerance): a run sampled every 60 s is exported at 300 s and
  Orekit is asked for every 60 s sample in between.
- CDM: Orekit places OBJECT1 of a keepsim CDM on its true EME2000 position (Orekit's own TEME -> EME2000 of
  the scenario epoch applied to keepsim's inertial state) to ``CDM_FRAME_TOLERANCE_M``; before the fix the
  TEME state labelled EME2000 was 41 km off.
- OPM: state and manoeuvres as Orekit reads them; ``ccsds-ndm`` reads the OEM, OPM and CDM.
- Read alike: an OEM segment mixing lines with and without accelerations (both drop the accelerations), and
  the OMMs both refuse for an unknown keyword.
- The export's burn-epoch states follow the run's own trajectory, drag included (``BURN_STATE_TOLERANCE_M``).

Orekit needs no data files here beyond the UTC-TAI table, written from keepsim's own leap-second table; the
Earth is given to Orekit's CCSDS parsers as a bare centre (no JPL ephemerides are needed for Earth-centred
messages). One JVM for the module.
"""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pytest

from sim.jobs.export.job import export_run
from sim.jobs.run import run
from sim.record.parquet import read_table
from tests.scenarios import write_small_scenario

#: Stated accuracy of an exported OEM between nodes (``keepsim export --interp-tolerance-m`` default), m.
OEM_TOLERANCE_M = 1.0
#: keepsim's truncated IAU-80 nutation against Orekit's full series (no EOP corrections), m at LEO radius.
CDM_FRAME_TOLERANCE_M = 5.0
EPOCH = np.datetime64("2026-01-01T00:00:00", "ns")



@pytest.fixture(scope="module")
def orekit(tmp_path_factory):
    """Orekit classes after the JVM is started with a UTC-TAI file and a bare Earth for the CCSDS parsers."""
    oj = pytest.importorskip("orekit_jpype")
    from sim.core.time import _LEAP_SECONDS

    data = tmp_path_factory.mktemp("orekit-data")
    months = "JAN FEB MAR APR MAY JUN JUL AUG SEP OCT NOV DEC".split()
    rows = []
    for day, tai_utc in _LEAP_SECONDS:  # USNO tai-utc.dat layout
        y, m, d = (int(x) for x in day.split("-"))
        jd = float((np.datetime64(day) - np.datetime64("1858-11-17")).astype(int)) + 2400000.5
        rows.append(f" {y} {months[m - 1]} {d:2d} =JD {jd:.1f}  TAI-UTC= {tai_utc:5.1f}       S + (MJD - 41317.) X "
                    "0.0      S")
    (data / "tai-utc.dat").write_text("\n".join(rows) + "\n")
    oj.initVM()
    from java.io import File
    from jpype import JImplements, JOverride
    from org.hipparchus.geometry.euclidean.threed import Vector3D
    from org.orekit.bodies import CelestialBodyFactory
    from org.orekit.data import DataContext, DataSource, DirectoryCrawler
    from org.orekit.files.ccsds.ndm import ParserBuilder
    from org.orekit.frames import FramesFactory
    from org.orekit.time import AbsoluteDate, TimeScalesFactory
    from org.orekit.utils import PVCoordinates, TimeStampedPVCoordinates

    DataContext.getDefault().getDataProvidersManager().addProvider(DirectoryCrawler(File(str(data))))

    @JImplements("org.orekit.bodies.CelestialBody")
    class _Earth:  # the centre of Earth-centred messages; nothing else of the body is used
        @JOverride
        def getName(self):
            return "Earth"

        @JOverride
        def getGM(self):
            return 3.986004418e14

        @JOverride
        def getInertiallyOrientedFrame(self):
            return FramesFactory.getGCRF()

        @JOverride
        def getBodyOrientedFrame(self):
            return FramesFactory.getGCRF()

        @JOverride
        def getPosition(self, date, frame):
            return Vector3D.ZERO

        @JOverride
        def getPVCoordinates(self, date, frame):
            return TimeStampedPVCoordinates(date, PVCoordinates.ZERO)

    earth = _Earth()

    @JImplements("org.orekit.bodies.CelestialBodyLoader")
    class _Loader:
        @JOverride
        def loadCelestialBody(self, name):
            return earth

    CelestialBodyFactory.addCelestialBodyLoader(CelestialBodyFactory.EARTH, _Loader())
    utc = TimeScalesFactory.getUTC()

    def date(t: np.datetime64):
        ns = int((np.datetime64(t, "ns") - EPOCH).astype(np.int64))
        return AbsoluteDate(2026, 1, 1, 0, 0, 0.0, utc).shiftedBy(ns / 1e9)

    return types.SimpleNamespace(parser=ParserBuilder(), source=lambda p: DataSource(str(p)), date=date,
                                 frames=FramesFactory, vector=Vector3D)


@pytest.fixture(scope="module")
def dense_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("rt")
    # sampled every 60 s (exported at 300 s, compared in between); a 30 m deadband, checked hourly, burns
    write_small_scenario(base / "scn.toml", name="roundtrip", duration_days=0.3, id_prefix="RT",
                         check_interval_s=3600.0, max_decay_km=0.03, sample_step_s=60.0)
    out = base / "run"
    run(base / "scn.toml", out, progress=False)
    return out


@pytest.fixture(scope="module")
def exported(dense_run, tmp_path_factory):
    dest = tmp_path_factory.mktemp("rt-files")
    written = export_run(dense_run, oem_dir=dest / "oem", opm_dir=dest / "opm", step_s=300.0)
    return written, read_table(dense_run, "samples"), read_table(dense_run, "manoeuvres")


def _xyz(v) -> np.ndarray:
    return np.array([v.getX(), v.getY(), v.getZ()])


def test_orekit_interpolates_keepsim_oem_between_nodes_within_the_stated_tolerance(orekit, exported):
    """Run sampled at 60 s, exported at 300 s, with burns: Orekit's ephemeris at every 60 s sample (4 of 5 are
    between nodes; those next to a burn interpolate up to a propagated pre-/post-burn node) is within
    OEM_TOLERANCE_M of the run's state. Measured (2026-12): worst 0.12 m, 2 min from a burn; 0.045 m on coast
    arcs (the export picks the fewest nodes whose Kepler-estimated error is within 1 m / 4: 3-5 nodes here)."""
    written, samples, manoeuvres = exported
    assert ((manoeuvres["status"] == "executed") & (manoeuvres["type"] == "impulse")).sum() >= 2
    worst = 0.0
    for path in written["oem"]:
        oem = orekit.parser.buildOemParser().parseMessage(orekit.source(path))
        (sid,) = list(oem.getSatellites().keySet())
        sat = oem.getSatellites().get(sid)
        segments = sat.getSegments()
        assert segments.size() >= 2
        for k in range(segments.size()):
            seg = segments.get(k)
            assert seg.getCoordinates().size() >= 2
            assert seg.getInterpolationSamples() == seg.getMetadata().getInterpolationDegree() + 1
        for k in range(segments.size() - 1):  # segments meet: the span is covered
            assert segments.get(k).getStop().durationFrom(segments.get(k + 1).getStart()) == 0.0
        prop = sat.getPropagator()
        g = samples[samples["sat_id"] == str(sid)].sort_values("t_ns")
        for t_ns, x in zip(g["t_ns"].to_numpy(), g[["x_m", "y_m", "z_m"]].to_numpy(float), strict=True):
            pv = prop.propagate(orekit.date(EPOCH + np.timedelta64(int(t_ns), "ns"))).getPVCoordinates()
            worst = max(worst, float(np.linalg.norm(_xyz(pv.getPosition()) - x)))
    assert worst < OEM_TOLERANCE_M, f"Orekit interpolation off by {worst:.3g} m"


OREKIT_OMM = Path(__file__).resolve().parents[3] / "shared" / "reference" / "external" / "orekit_ccsds" / "odm" / "omm"


@pytest.mark.skipif(not OREKIT_OMM.is_dir(), reason="shared/reference/external not beside the clone")
def test_orekit_and_keepsim_refuse_the_same_omms_for_their_keywords(orekit, tmp_path):
    """Orekit's ``OMM-wrong-keyword.txt`` and a hand-made XML OMM with a misspelt ``BSTAR`` are refused by both
    Orekit's ``OmmParser`` and keepsim (:func:`sim.io.ccsds.check_omm`); the standard's examples by neither."""
    from sim.io.ccsds import CcsdsFormatError, check_omm

    xml = (OREKIT_OMM / "OMMExample4.xml").read_text().replace("<BSTAR>-.47102E-5</BSTAR>",
                                                               "<BSTARR>-.47102E-5</BSTARR>")
    (tmp_path / "misspelt.xml").write_text(xml)
    cases = {OREKIT_OMM / "OMM-wrong-keyword.txt": True, tmp_path / "misspelt.xml": True,
             OREKIT_OMM / "OMMExample1.txt": False, OREKIT_OMM / "OMMExample4.xml": False,
             OREKIT_OMM / "OMM-with-units.xml": False}
    for path, refused in cases.items():
        try:
            orekit.parser.buildOmmParser().parseMessage(orekit.source(path))
            orekit_refuses = False
        except Exception:  # org.orekit.errors.OrekitException (unexpected keyword / element)
            orekit_refuses = True
        try:
            check_omm(path.read_text(), path.name)
            keepsim_refuses = False
        except CcsdsFormatError:
            keepsim_refuses = True
        assert orekit_refuses == keepsim_refuses == refused, path.name


#: Largest error of a burn-epoch state of the export (propagated from a sample up to 150 s away, with the
#: residual acceleration fitted on the samples around the burn) against the run's own trajectory, m.
#: Measured (2026-12, 400 km, 10 m^2 / 260 kg, run sampled every 300 s): 0.24 mm, against 73 mm when the
#: states were propagated under gravity alone.
BURN_STATE_TOLERANCE_M = 1e-3


def test_burn_epoch_states_follow_the_run_with_its_drag(dense_run, monkeypatch):
    """The run's samples every 300 s (as a default run gives them) yield the states at the burns that its 60 s
    samples give (those propagate at most 30 s from a sample: ~1 um) to BURN_STATE_TOLERANCE_M; propagated
    under gravity alone, as before, they were centimetres off (the run's drag, ~7e-6 m/s^2 here)."""
    import sim.jobs.export.oem as export_oem
    from sim.jobs.export.job import STATE_COLUMNS

    samples, manoeuvres = read_table(dense_run, "samples"), read_table(dense_run, "manoeuvres")
    burns = export_oem.burn_impulses(manoeuvres)
    fitted, gravity_only = [], []
    for sid, g in samples.groupby("sat_id"):
        g = g.sort_values("t_ns")
        t, x = g["t_ns"].to_numpy(np.int64), g[list(STATE_COLUMNS)].to_numpy(float)
        truth = {a[0][0]: a[1][0] for a in export_oem.arc_nodes(t, x, burns.get(sid, []))[1:]}
        coarse = t % 300_000_000_000 == 0
        off_grid = [tb for tb, _ in burns.get(sid, []) if tb % 300_000_000_000 and t[coarse][0] < tb < t[-1]]
        for errors in (fitted, gravity_only):
            with monkeypatch.context() as m:
                if errors is gravity_only:  # as before: no residual acceleration
                    m.setattr(export_oem, "residual_acceleration_rtn", lambda *_args: np.zeros(3))
                errors += [np.linalg.norm(a[1][0][:3] - truth[a[0][0]][:3])
                           for a in export_oem.arc_nodes(t[coarse], x[coarse], burns.get(sid, []))[1:]
                           if a[0][0] in off_grid]
    assert len(fitted) >= 4
    assert max(fitted) < BURN_STATE_TOLERANCE_M, f"burn-epoch state off by {max(fitted):.3g} m"
    assert max(gravity_only) > 10 * BURN_STATE_TOLERANCE_M  # the defect this pins: drag left out


#: An OEM segment mixing data lines with and without accelerations (CCSDS 502.0-B-2/-B-3 sec. 5.2.4).
MIXED_ACCELERATION_OEM = """CCSDS_OEM_VERS = 2.0
CREATION_DATE = 2026-01-01T00:00:00
ORIGINATOR = KEEPSIM TESTS
META_START
OBJECT_NAME = SAT-M
OBJECT_ID = 2026-001M
CENTER_NAME = EARTH
REF_FRAME = EME2000
TIME_SYSTEM = UTC
START_TIME = 2026-01-01T00:00:00
STOP_TIME = 2026-01-01T00:02:00
INTERPOLATION = HERMITE
INTERPOLATION_DEGREE = 2
META_STOP
2026-01-01T00:00:00 6878.137 0.0 0.0 0.0 7.612607 0.0 -0.008425 0.0 0.0
2026-01-01T00:01:00 6871.9 456.3 12.5 -0.2082 7.6058 0.2079
2026-01-01T00:02:00 6853.2 911.8 25.0 -0.4159 7.5853 0.4153 -0.008395 -0.000559 -0.0000153
"""


def test_orekit_and_keepsim_read_an_oem_mixing_lines_with_and_without_accelerations_alike(orekit, tmp_path):
    """Orekit accepts the mixed segment and, since one line has no acceleration, drops the accelerations of the
    whole segment (``CartesianDerivativesFilter.USE_PV``); keepsim reads the same positions and velocities and
    no accelerations (``a_eci_mps2`` None)."""
    from org.orekit.utils import CartesianDerivativesFilter

    from sim.io.ccsds import read_oem

    path = tmp_path / "mixed.oem"
    path.write_text(MIXED_ACCELERATION_OEM)
    seg = orekit.parser.buildOemParser().parseMessage(orekit.source(path)).getSegments().get(0)
    assert seg.getData().getAvailableDerivatives() == CartesianDerivativesFilter.USE_PV
    (mine,) = read_oem(path).segments
    assert mine.a_eci_mps2 is None
    coords = seg.getCoordinates()
    assert coords.size() == len(mine.t_ns) == 3
    for k in range(3):
        assert np.array_equal(_xyz(coords.get(k).getPosition()), mine.r_eci_m[k])
        assert np.array_equal(_xyz(coords.get(k).getVelocity()), mine.v_eci_mps[k])


def test_orekit_reads_an_eme2000_oem_on_the_true_eme2000_positions(orekit, dense_run, tmp_path):
    """``--frame EME2000``: Orekit's ephemeris equals Orekit's own TEME (of the scenario epoch) -> EME2000 of the
    run's states, to the frame tolerance plus the interpolation tolerance."""
    samples = read_table(dense_run, "samples")
    written = export_run(dense_run, oem_dir=tmp_path / "eme", frame="EME2000", step_s=300.0)
    teme = orekit.frames.getTEME().getTransformTo(orekit.frames.getEME2000(), orekit.date(EPOCH))
    oem = orekit.parser.buildOemParser().parseMessage(orekit.source(written["oem"][0]))
    (sid,) = list(oem.getSatellites().keySet())
    prop = oem.getSatellites().get(sid).getPropagator()
    g = samples[samples["sat_id"] == str(sid)].sort_values("t_ns").iloc[::37]
    for t_ns, x in zip(g["t_ns"].to_numpy(), g[["x_m", "y_m", "z_m"]].to_numpy(float), strict=True):
        got = _xyz(prop.propagate(orekit.date(EPOCH + np.timedelta64(int(t_ns), "ns"))).getPVCoordinates()
                   .getPosition())
        want = _xyz(teme.transformPosition(orekit.vector(*x.tolist())))
        assert np.linalg.norm(got - want) < CDM_FRAME_TOLERANCE_M + OEM_TOLERANCE_M


def test_orekit_places_cdm_object1_on_its_true_eme2000_position(orekit, tmp_path):
    """A keepsim CDM states EME2000 and holds EME2000: Orekit's TEME (of the scenario epoch, keepsim's fixed
    inertial frame) -> EME2000 of the TEME state agrees to CDM_FRAME_TOLERANCE_M; CREATION_DATE is now."""
    from sim.conjunction.assess import encounter_cdm
    from sim.io.ccsds import write_cdm

    r1 = np.array([6778137.0 * np.cos(0.4), 6778137.0 * np.sin(0.4), 1.2e6])
    v1 = np.array([-4.6e3, 5.0e3, 3.3e3])
    enc = types.SimpleNamespace(tca_s=np.array([7200.0]), r1=r1[None], v1=v1[None],
                                r2=(r1 + [120.0, -40.0, 80.0])[None], v2=(v1 + [0.0, -9.0e3, 4.0e3])[None],
                                miss_m=np.array([150.0]), miss_rtn_m=np.array([[10.0, 20.0, 30.0]]))
    cov = np.diag([100.0, 900.0, 100.0])
    cdm = encounter_cdm(enc, 0, ("SAT-A", "DEB-B"), EPOCH, cov, cov, 1e-5, 20.0, 0.0)
    path = tmp_path / "keepsim.cdm"
    write_cdm(path, cdm)
    back = orekit.parser.buildCdmParser().parseMessage(orekit.source(path))
    assert str(back.getMetadataObject1().getRefFrame().getName()) == "EME2000"
    got = _xyz(back.getDataObject1().getStateVectorBlock().getPositionVector())
    teme = orekit.frames.getTEME().getTransformTo(orekit.frames.getEME2000(), orekit.date(EPOCH))
    true_eme = _xyz(teme.transformPosition(orekit.vector(*r1.tolist())))
    assert np.linalg.norm(got - true_eme) < CDM_FRAME_TOLERANCE_M
    assert np.linalg.norm(r1 - true_eme) > 30e3  # the TEME state itself, labelled EME2000, is tens of km off
    created = back.getHeader().getCreationDate()
    now = orekit.date(np.datetime64("now", "ns"))
    assert abs(created.durationFrom(now)) < 600.0
    tca = back.getRelativeMetadata().getTca()
    assert abs(tca.durationFrom(orekit.date(EPOCH + np.timedelta64(7200, "s")))) < 1e-6


def test_orekit_reads_keepsim_opm_state_and_manoeuvres(orekit, exported):
    written, samples, manoeuvres = exported
    for path in written["opm"]:
        opm = orekit.parser.buildOpmParser().parseMessage(orekit.source(path))
        name = str(opm.getMetadata().getObjectName())
        first = samples[(samples["sat_id"] == name) & (samples["t_ns"] == 0)].iloc[0]
        pv = opm.getData().getStateVectorBlock().toTimeStampedPVCoordinates()
        assert np.linalg.norm(_xyz(pv.getPosition()) - first[["x_m", "y_m", "z_m"]].to_numpy(float)) < 1e-3
        n_exec = ((manoeuvres["sat_id"] == name) & (manoeuvres["status"] == "executed")).sum()
        assert opm.getManeuvers().size() == n_exec > 0


def test_ccsds_ndm_reads_every_file_keepsim_writes(exported, tmp_path):
    """``ccsds-ndm`` (an independent Python parser of the CCSDS schemas) reads keepsim's OEM, OPM and CDM."""
    ndm = pytest.importorskip("ccsds_ndm.ndm_io")
    from sim.conjunction.assess import encounter_cdm
    from sim.io.ccsds import read_oem, write_cdm

    written, _, _ = exported
    io = ndm.NdmIo()
    for path in written["oem"]:
        doc, mine = io.from_path(path), read_oem(path)
        segs = doc.body.segment
        assert len(segs) == len(mine.segments)
        sv = segs[0].data.state_vector[1]
        assert float(sv.x.value) * 1e3 == pytest.approx(mine.segments[0].r_eci_m[1, 0], abs=1e-6)
        assert segs[0].metadata.interpolation_degree == mine.segments[0].interpolation_degree
    for path in written["opm"]:
        doc = io.from_path(path)
        assert type(doc).__name__ == "Opm" and doc.body.segment.data.state_vector.x.value
    r1, v1 = np.array([6.9e6, 0.0, 0.0]), np.array([0.0, 7.6e3, 0.0])
    enc = types.SimpleNamespace(tca_s=np.array([60.0]), r1=r1[None], v1=v1[None], r2=(r1 + 50.0)[None],
                                v2=(v1 + [0.0, 0.0, 1.0e4])[None], miss_m=np.array([86.6]),
                                miss_rtn_m=np.array([[50.0, 50.0, 50.0]]))
    path = tmp_path / "k.cdm"
    write_cdm(path, encounter_cdm(enc, 0, ("A", "B"), EPOCH, np.eye(3) * 100.0, np.eye(3) * 100.0, 1e-6, 10.0, 0.0))
    doc = io.from_path(path)
    assert type(doc).__name__ == "Cdm" and len(doc.body.segment) == 2
