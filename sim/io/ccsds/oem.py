"""CCSDS OEM in KVN: orbit ephemeris messages (CCSDS 502.0-B-2, 2009, sec. 5) to and from :class:`Oem` in SI.

OEM segments: a META block + data lines ``epoch x y z vx vy vz [ax ay az]`` in km, km/s, km/s^2, and optional
covariance blocks in km^2, km^2/s, km^2/s^2 (m^2... inside). Re-exported by :mod:`sim.io.ccsds`.

The acceleration is optional on each data line (CCSDS 502.0-B-2 and -B-3, sec. 5.2.4): a segment may
mix lines with and without it. Such a segment is read as Orekit's ``OemParser`` reads it: one line without
acceleration makes the accelerations unavailable for the whole segment (Orekit's ``OemData.addData`` then
interpolates positions and velocities only, ``CartesianDerivativesFilter.USE_PV``), so ``a_eci_mps2`` is None
and the given accelerations are ignored; a segment with an acceleration on every line keeps them.
A header or META keyword the standard does not define is an error naming its line.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.io.ccsds import kvn
from sim.io.ccsds.kvn import KM, CcsdsFormatError, Line, format_ccsds_time, parse_ccsds_time

__all__ = ["Oem", "OemCovariance", "OemSegment", "format_oem", "parse_oem", "read_oem", "write_oem"]

_OEM_COV_SCALE = 1e6  # km^2, km^2/s, km^2/s^2 -> m^2, m^2/s, m^2/s^2


@dataclass(frozen=True, eq=False)
class OemCovariance:
    """One OEM covariance block: ``cov_m2`` (6, 6) in m^2, m^2/s, m^2/s^2; ``ref_frame`` None = segment's."""

    epoch: np.datetime64
    cov_m2: np.ndarray
    ref_frame: str | None = None


@dataclass(frozen=True, eq=False)
class OemSegment:
    """One OEM segment: samples at ``epoch + t_ns`` (int64 ns, increasing), ``r_eci_m`` (n, 3) m,
    ``v_eci_mps`` (n, 3) m/s, optional ``a_eci_mps2`` (n, 3) m/s^2, in ``ref_frame`` about ``center_name``."""

    object_name: str
    object_id: str
    epoch: np.datetime64
    t_ns: np.ndarray
    r_eci_m: np.ndarray
    v_eci_mps: np.ndarray
    a_eci_mps2: np.ndarray | None = None
    ref_frame: str = "EME2000"
    center_name: str = "EARTH"
    interpolation: str | None = None
    interpolation_degree: int | None = None
    covariances: tuple = ()
    comments: tuple = ()
    metadata: dict = field(default_factory=dict)

    @property
    def times(self) -> np.ndarray:
        """Sample epochs, ``datetime64[ns]``."""
        return np.datetime64(self.epoch, "ns") + np.asarray(self.t_ns, dtype=np.int64).astype("timedelta64[ns]")


@dataclass(frozen=True, eq=False)
class Oem:
    """An OEM file: one or more segments (e.g. one per satellite)."""

    segments: tuple
    originator: str = "KEEPSIM"
    creation_date: np.datetime64 | None = None
    version: str = "2.0"
    comments: tuple = ()


_OEM_META_REQ = ("OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME", "TIME_SYSTEM", "START_TIME", "STOP_TIME")
#: Every keyword of an OEM META block (CCSDS 502.0-B-2 table 5-3, -B-3 table 5-3) besides COMMENT.
_OEM_META = frozenset(_OEM_META_REQ + ("REF_FRAME_EPOCH", "USEABLE_START_TIME", "USEABLE_STOP_TIME", "INTERPOLATION",
                                       "INTERPOLATION_DEGREE"))


def _known(src, ln: Line, keywords: frozenset, where: str) -> None:
    """An OEM keyword outside ``keywords`` is an error (:func:`sim.io.ccsds.kvn.unknown_keyword`; no reader of
    OEMs has a lenient mode)."""
    if ln.key not in keywords:
        kvn.unknown_keyword(src, ln, f"unknown OEM keyword in {where} (not in CCSDS 502.0-B-2/-B-3)", True, [])


def _oem_segment(src, meta: list[Line], body: list[Line], start_no: int) -> OemSegment:
    kv = {}
    for ln in meta:
        if ln.key in kv:
            raise CcsdsFormatError(src, ln.no, ln.key, "repeated in META block")
        if ln.key == "COMMENT":
            continue
        if ln.key is None:
            raise CcsdsFormatError(src, ln.no, "", f"expected 'KEYWORD = value' in META block, got {ln.value!r}")
        _known(src, ln, _OEM_META, "the META block")
        kv[ln.key] = ln
    kvn.need(src, kv, _OEM_META_REQ, "the META block", start_no)
    kvn.check_utc(src, kv["TIME_SYSTEM"])
    start, stop = kvn.epoch(src, kv["START_TIME"]), kvn.epoch(src, kv["STOP_TIME"])
    rows, covs, comments = [], [], [c.value for c in meta if c.key == "COMMENT"]
    k = 0
    while k < len(body):
        ln = body[k]
        if ln.key == "COVARIANCE_START":
            end = next((j for j in range(k, len(body)) if body[j].key == "COVARIANCE_STOP"), None)
            if end is None:
                raise CcsdsFormatError(src, ln.no, "COVARIANCE_STOP", "missing after COVARIANCE_START")
            covs += _oem_covariances(src, body[k + 1:end], ln.no)
            k = end
        elif ln.key == "COMMENT":
            comments.append(ln.value)
        elif ln.key is None:
            rows.append(ln)
        else:
            raise CcsdsFormatError(src, ln.no, ln.key, "unexpected in an OEM data section")
        k += 1
    if not rows:
        raise CcsdsFormatError(src, start_no, "", "segment without ephemeris data lines")
    times, vals = [], []
    for ln in rows:
        parts = ln.value.split()
        if len(parts) not in (7, 10):
            raise CcsdsFormatError(src, ln.no, "", f"ephemeris line needs 7 or 10 fields, got {len(parts)}")
        try:
            times.append(parse_ccsds_time(parts[0]))
            vals.append([float(p) for p in parts[1:]])
        except ValueError as exc:
            raise CcsdsFormatError(src, ln.no, "", f"bad ephemeris line ({exc})") from None
        if not np.all(np.isfinite(vals[-1])):
            raise CcsdsFormatError(src, ln.no, "", "non-finite number in an ephemeris line")
        if len(times) > 1 and times[-1] <= times[-2]:
            raise CcsdsFormatError(src, ln.no, "", "epochs must increase within a segment")
        if not start <= times[-1] <= stop:
            raise CcsdsFormatError(src, ln.no, "", f"epoch {parts[0]} outside START_TIME..STOP_TIME")
    t = np.array(times, dtype="datetime64[ns]")
    x = np.array([v[:6] for v in vals] if len({len(v) for v in vals}) > 1 else vals) * KM
    deg = kv.get("INTERPOLATION_DEGREE")
    extra = {k: kvn.raw(v) for k, v in kv.items() if k not in _OEM_META_REQ + ("INTERPOLATION", "INTERPOLATION_DEGREE")}
    return OemSegment(kv["OBJECT_NAME"].value, kv["OBJECT_ID"].value, t[0], (t - t[0]).astype(np.int64),
                      x[:, :3], x[:, 3:6], x[:, 6:9] if x.shape[1] == 9 else None, kv["REF_FRAME"].value,
                      kv["CENTER_NAME"].value, kv["INTERPOLATION"].value if "INTERPOLATION" in kv else None,
                      int(kvn.num(src, deg)) if deg is not None else None, tuple(covs), tuple(comments), extra)


def _oem_covariances(src, lines: list[Line], start_no: int) -> list[OemCovariance]:
    """Covariance blocks: ``EPOCH``, optional ``COV_REF_FRAME``, 6 lower-triangle rows (km^2, km^2/s, ...)."""
    out, k = [], 0
    lines = [ln for ln in lines if ln.key != "COMMENT"]
    while k < len(lines):
        if lines[k].key != "EPOCH":
            raise CcsdsFormatError(src, lines[k].no, lines[k].key or "", "expected EPOCH to start a covariance")
        epoch, frame = kvn.epoch(src, lines[k]), None
        k += 1
        if k < len(lines) and lines[k].key == "COV_REF_FRAME":
            frame, k = lines[k].value, k + 1
        rows = lines[k:k + 6]
        if len(rows) != 6 or any(r.key is not None for r in rows):
            raise CcsdsFormatError(src, rows[0].no if rows else start_no, "", "covariance needs 6 rows")
        c = np.zeros((6, 6))
        for i, r in enumerate(rows):
            try:
                vals = [float(x) for x in r.value.split()]
            except ValueError:
                raise CcsdsFormatError(src, r.no, "", f"non-numeric covariance row {r.value!r}") from None
            if len(vals) != i + 1 or not np.all(np.isfinite(vals)):
                raise CcsdsFormatError(src, r.no, "", f"covariance row {i + 1} needs {i + 1} finite numbers")
            c[i, :i + 1] = vals
        out.append(OemCovariance(epoch, (c + np.tril(c, -1).T) * _OEM_COV_SCALE, frame))
        k += 6
    return out


def parse_oem(text: str, source: str = "<oem>") -> Oem:
    """Parse a KVN OEM (CCSDS 502.0-B-2 sec. 5) into :class:`Oem` (SI, ``t_ns`` from each first sample)."""
    lines = kvn.lex(text, source)
    if not lines or lines[0].key != "CCSDS_OEM_VERS":
        raise CcsdsFormatError(source, lines[0].no if lines else 0, "CCSDS_OEM_VERS", "must be the first keyword")
    head, k = {}, 0
    comments = []
    while k < len(lines) and lines[k].key != "META_START":
        ln = lines[k]
        if ln.key == "COMMENT":
            comments.append(ln.value)
        elif ln.key is None:
            raise CcsdsFormatError(source, ln.no, "", f"unexpected line before META_START: {ln.value!r}")
        else:
            _known(source, ln, kvn.ODM_HEADER | {"CCSDS_OEM_VERS"}, "the header")
            head[ln.key] = ln
        k += 1
    kvn.need(source, head, ("CREATION_DATE", "ORIGINATOR"), "the header", lines[0].no)
    segments = []
    while k < len(lines):
        start = lines[k].no
        stop = next((j for j in range(k, len(lines)) if lines[j].key == "META_STOP"), None)
        if stop is None:
            raise CcsdsFormatError(source, start, "META_STOP", "missing")
        nxt = next((j for j in range(stop, len(lines)) if lines[j].key == "META_START"), len(lines))
        segments.append(_oem_segment(source, lines[k + 1:stop], lines[stop + 1:nxt], start))
        k = nxt
    if not segments:
        raise CcsdsFormatError(source, 0, "META_START", "no segment in the file")
    return Oem(tuple(segments), head["ORIGINATOR"].value, kvn.epoch(source, head["CREATION_DATE"]),
               head["CCSDS_OEM_VERS"].value, tuple(comments))


def read_oem(path) -> Oem:
    """Read a KVN OEM file (see :func:`parse_oem`)."""
    return parse_oem(kvn.read(path), str(path))


def format_oem(oem: Oem, *, time_decimals: int = 6) -> str:
    """KVN text of an :class:`Oem`: km, km/s (and km/s^2), every number written with full double precision."""
    created = oem.creation_date if oem.creation_date is not None else np.datetime64("now", "ns")
    out = [kvn.kv("CCSDS_OEM_VERS", oem.version), *[f"COMMENT {c}" for c in oem.comments],
           kvn.kv("CREATION_DATE", format_ccsds_time(created, 3)), kvn.kv("ORIGINATOR", oem.originator)]
    for seg in oem.segments:
        t = seg.times
        r, v = np.atleast_2d(seg.r_eci_m) / KM, np.atleast_2d(seg.v_eci_mps) / KM
        if not (r.shape == v.shape == (t.size, 3)) or t.size == 0:
            raise ValueError(f"OemSegment {seg.object_name}: t_ns ({t.size},), r_eci_m {r.shape} and v_eci_mps "
                             f"{v.shape} must give n >= 1 samples of 3 components")
        if np.any(np.diff(t) <= np.timedelta64(0, "ns")):
            raise ValueError(f"OemSegment {seg.object_name}: t_ns must increase")
        out += ["", "META_START", kvn.kv("OBJECT_NAME", seg.object_name), kvn.kv("OBJECT_ID", seg.object_id),
                kvn.kv("CENTER_NAME", seg.center_name), kvn.kv("REF_FRAME", seg.ref_frame)]
        out += [kvn.kv(k, val) for k, val in seg.metadata.items() if k == "REF_FRAME_EPOCH"]
        out += [kvn.kv("TIME_SYSTEM", "UTC"), kvn.kv("START_TIME", format_ccsds_time(t[0], time_decimals))]
        out += [kvn.kv(k, val) for k, val in seg.metadata.items() if k != "REF_FRAME_EPOCH"]
        out.append(kvn.kv("STOP_TIME", format_ccsds_time(t[-1], time_decimals)))
        if seg.interpolation is not None:
            out.append(kvn.kv("INTERPOLATION", seg.interpolation))
        if seg.interpolation_degree is not None:
            out.append(kvn.kv("INTERPOLATION_DEGREE", int(seg.interpolation_degree)))
        out += ["META_STOP", ""] + [f"COMMENT {c}" for c in seg.comments]
        acc = None if seg.a_eci_mps2 is None else np.atleast_2d(seg.a_eci_mps2) / KM
        for i in range(t.size):
            row = [format_ccsds_time(t[i], time_decimals), *(repr(float(x)) for x in np.r_[r[i], v[i]])]
            row += [] if acc is None else [repr(float(x)) for x in acc[i]]
            out.append(" ".join(row))
        if seg.covariances:
            out += ["", "COVARIANCE_START"]
            for cv in seg.covariances:
                out.append(kvn.kv("EPOCH", format_ccsds_time(cv.epoch, time_decimals)))
                if cv.ref_frame is not None:
                    out.append(kvn.kv("COV_REF_FRAME", cv.ref_frame))
                c = np.asarray(cv.cov_m2) / _OEM_COV_SCALE
                out += [" ".join(kvn.float_text(c[i, j]) for j in range(i + 1)) for i in range(6)]
            out.append("COVARIANCE_STOP")
    return "\n".join(out) + "\n"


def write_oem(path, segments, *, originator: str = "KEEPSIM", creation_date=None, time_decimals: int = 6) -> None:
    """Write OEM segments (an :class:`Oem` or a sequence of :class:`OemSegment`) to ``path`` in KVN."""
    oem = segments if isinstance(segments, Oem) else Oem(tuple(segments), originator, creation_date)
    kvn.write(path, format_oem(oem, time_decimals=time_decimals))
