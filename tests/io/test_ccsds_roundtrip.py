"""Every CCSDS file keepsim writes, read by independent parsers: Orekit 13 (``orekit-jpype``) and ``ccsds-ndm``.

- OEM: Orekit's ephemeris built from keepsim's OEM (its own Hermite interpolation on INTERPOLATION_DEGREE + 1
  nodes, across the segments that meet at the burns) matches the run's own states *between nodes* to
  ``OEM_TOLERANCE_M`` (the export's stated tolerance): a run sampled every 60 s is exported at 300 s and
  Orekit is asked for every 60 s sample in between.
- CDM: Orekit places OBJECT1 of a keepsim CDM on its true EME2000 position (Orekit's own TEME -> EME2000 of
  the scenario epoch applied to keepsim's inertial state) to ``CDM_FRAME_TOLERANCE_M``; before the fix the
  TEME state labelled EME2000 was 41 km off.
- OPM: state and manoeuvres as Orekit reads them; ``ccsds-ndm`` reads the OEM, OPM and CDM.

Orekit needs no data files here beyond the UTC-TAI table, written from keepsim's own leap-second table; the
Earth is given to Orekit's CCSDS parsers as a bare centre (no JPL ephemerides are needed for Earth-centred
messages). One JVM for the module.
"""

from __future__ import annotations

import types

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
