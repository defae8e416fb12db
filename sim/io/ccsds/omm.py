"""CCSDS OMM keywords (CCSDS 502.0-B-2, 2009, sec. 4; -B-3, 2023): the one unknown-keyword rule for OMMs.

keepsim reads the mean elements of an OMM through :mod:`sim.io.tle` (SGP4); this module checks, before that,
that every keyword of the message (KVN or XML, lexed by :func:`sim.io.ccsds.kvn.lex`, so errors carry the
line of either file) is one the standard defines: header, metadata, mean elements, spacecraft parameters, TLE
parameters, covariance and ``USER_DEFINED_*``. Another keyword is an error naming the file, the line and the
keyword, as for a CDM (:func:`sim.io.ccsds.kvn.unknown_keyword`): a misspelt ``BSTAR`` must not silently
become a zero drag term. Re-exported by :mod:`sim.io.ccsds`.
"""

from __future__ import annotations

from sim.io.ccsds import kvn

__all__ = ["OMM_KEYWORDS", "check_omm"]

#: Every keyword of an OMM (CCSDS 502.0-B-2 tables 4-1..4-4 and 502.0-B-3 table 4-1: ``CLASSIFICATION``,
#: ``MESSAGE_ID``, ``BTERM``, ``AGOM``), besides ``COMMENT`` and ``USER_DEFINED_*``.
OMM_KEYWORDS = kvn.ODM_HEADER | kvn.ODM_COVARIANCE | frozenset("""
CCSDS_OMM_VERS OBJECT_NAME OBJECT_ID CENTER_NAME REF_FRAME REF_FRAME_EPOCH TIME_SYSTEM MEAN_ELEMENT_THEORY
EPOCH SEMI_MAJOR_AXIS MEAN_MOTION ECCENTRICITY INCLINATION RA_OF_ASC_NODE ARG_OF_PERICENTER MEAN_ANOMALY GM
MASS SOLAR_RAD_AREA SOLAR_RAD_COEFF DRAG_AREA DRAG_COEFF
EPHEMERIS_TYPE CLASSIFICATION_TYPE NORAD_CAT_ID ELEMENT_SET_NO REV_AT_EPOCH BSTAR BTERM MEAN_MOTION_DOT
MEAN_MOTION_DDOT AGOM
""".split())


def check_omm(text: str, source: str = "<omm>", *, strict: bool = True) -> tuple[str, ...]:
    """Check every keyword of one or several OMMs (KVN, or an XML ``omm``/``ndm`` document) against
    :data:`OMM_KEYWORDS`; returns the warnings (``strict=False``), else raises :class:`CcsdsFormatError` as
    ``"<file>:<line>: <KEYWORD>: unknown OMM keyword ..."``. Values are left to the reader of the elements.

    >>> check_omm("CCSDS_OMM_VERS = 2.0\\nBSTAR = 0.0001\\nBSTARR = 0.0001\\n", "goes.omm", strict=False)
    ('goes.omm:3: BSTARR: unknown OMM keyword (not in CCSDS 502.0-B-2/-B-3); not interpreted',)
    """
    warnings: list[str] = []
    for ln in kvn.lex(text, source, several=True):
        if ln.key is None or ln.key == "COMMENT" or ln.key in OMM_KEYWORDS or ln.key.startswith("USER_DEFINED_"):
            continue
        kvn.unknown_keyword(source, ln, "unknown OMM keyword (not in CCSDS 502.0-B-2/-B-3)", strict, warnings)
    return tuple(warnings)
