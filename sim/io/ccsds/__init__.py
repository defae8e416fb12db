"""CCSDS navigation data messages, KVN or XML: CDM (conjunctions), OEM (ephemerides), OPM (states, manoeuvres),
and the keywords of the OMM (mean elements, read through SGP4 by :mod:`sim.io.tle`).

- CDM: CCSDS 508.0-B-1, *Conjunction Data Message* (2013). Header, relative metadata/data (TCA, miss,
  relative RTN state, Pc) and two object sections (metadata, OD data, state in km, km/s, RTN covariance
  lower triangle in m^2, m^2/s, m^2/s^2). ``COMMENT HBR = 10 [m]`` (CARA's convention) becomes ``hbr_m``.
- OEM and OPM: CCSDS 502.0-B-2, *Orbit Data Messages* (2009), sections 5 and 3. OEM segments (META
  block + data lines ``epoch x y z vx vy vz [ax ay az]`` in km, km/s, km/s^2, optional covariance blocks in
  km^2...) and OPM with a state vector, spacecraft parameters and MANEUVER blocks (``MAN_DV_1..3`` in km/s).

XML messages (CCSDS 505.0-B, NDM/XML) are lexed into the same keyword lines (:mod:`sim.io.ccsds.xml`), so
every reader takes both. SI inside (m, m/s, s, kg); km and km/s exist only in the text, and every ``[unit]``
read is checked against the unit the standard prescribes for its keyword. Epochs are ``numpy.datetime64[ns]`` UTC; only
``TIME_SYSTEM = UTC`` is accepted (other time scales would shift every epoch by tens of seconds).
Keywords keepsim does not interpret are kept verbatim (``extra``/``metadata``/``data`` dicts) and written
back. A keyword the standard does not define is an error in every message, as Orekit has it (one rule,
``kvn.unknown_keyword``); ``strict=False`` of :func:`parse_cdm` (``keepsim pc --cdm --lenient``) and of
:func:`check_omm` turns it into a warning. Malformed input raises :class:`CcsdsFormatError` (a ``ValueError``) as
``"<file>:<line>: <KEYWORD>: <what is wrong>"``.

Example
-------
>>> import numpy as np
>>> seg = OemSegment("SAT-1", "2026-001A", np.datetime64("2026-01-01T00:00:00", "ns"), np.array([0, 60 * 10**9]),
...                  np.array([[7.0e6, 0, 0], [6.99e6, 4.5e5, 0]]), np.array([[0, 7.5e3, 0], [-480.0, 7.48e3, 0]]))
>>> back = parse_oem(format_oem(Oem((seg,), creation_date=np.datetime64("2026-01-01", "ns"))))
>>> back.segments[0].r_eci_m[1].tolist(), str(back.segments[0].times[1])
([6990000.0, 450000.0, 0.0], '2026-01-01T00:01:00.000000000')
"""

from __future__ import annotations

from sim.io.ccsds.cdm import Cdm, CdmObject, format_cdm, parse_cdm, read_cdm, write_cdm
from sim.io.ccsds.kvn import CcsdsFormatError, format_ccsds_time, parse_ccsds_time
from sim.io.ccsds.oem import Oem, OemCovariance, OemSegment, format_oem, parse_oem, read_oem, write_oem
from sim.io.ccsds.omm import OMM_KEYWORDS, check_omm
from sim.io.ccsds.opm import Opm, OpmManeuver, format_opm, opm_maneuvers_from_plan, parse_opm, read_opm, write_opm
from sim.io.ccsds.xml import xml_message_type

__all__ = [
    "OMM_KEYWORDS",
    "CcsdsFormatError",
    "Cdm",
    "CdmObject",
    "Oem",
    "OemCovariance",
    "OemSegment",
    "Opm",
    "OpmManeuver",
    "check_omm",
    "format_ccsds_time",
    "format_cdm",
    "format_oem",
    "format_opm",
    "opm_maneuvers_from_plan",
    "parse_ccsds_time",
    "parse_cdm",
    "parse_oem",
    "parse_opm",
    "read_cdm",
    "read_oem",
    "read_opm",
    "write_cdm",
    "write_oem",
    "write_opm",
    "xml_message_type",
]
