"""Initial states from files: CCSDS OEM (interpolated), CCSDS OMM and TLE (SGP4), for ``[[imports]]`` tables.

A scenario's ``[[imports]]`` table names a file; every object in it (or those listed in ``objects``)
becomes an explicit satellite with an osculating Cartesian state in keepsim's inertial frame, taken at
the import's ``epoch_utc`` (default: the scenario epoch):

- TLE / 3LE and OMM (KVN or XML): SGP4 (:mod:`sim.io.tle`) propagates each element set to the epoch.
  SGP4 gives TEME coordinates, which keepsim uses as its inertial frame without rotation (see
  :mod:`sim.io.tle` for why).
- OEM (CCSDS 502.0-B-2, KVN or XML): the segment of each object that covers the epoch is interpolated there, with
  Hermite interpolation on positions and velocities (default, and for ``INTERPOLATION = HERMITE``) or
  Lagrange interpolation of each component (``INTERPOLATION = LAGRANGE``), on ``INTERPOLATION_DEGREE + 1``
  nodes (default 8) centred on the epoch; an epoch on a node returns that node. Where two segments meet
  (a manoeuvre), the later segment is used. ``REF_FRAME`` TEME is taken as is; TOD, EME2000, J2000,
  GCRF and ICRF are rotated to TEME with :func:`sim.kernels.rotations.eme2000_to_teme_matrix` (GCRF and ICRF
  are treated as EME2000: the 23 mas frame bias, < 1 m at LEO, is ignored); other frames are refused.

When ``epoch_utc`` differs from the scenario epoch, the state taken at ``epoch_utc`` *is used as the state
at the scenario epoch* (a relabelling in time, to start a study from a file's geometry at a chosen date);
leave it unset for a physically consistent start.

Every problem raises :class:`ImportFileError` naming the field of the ``[[imports]]`` table (``file``,
``epoch_utc``, ``objects``) and, for a malformed file, the file's own ``file:line: field: message``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.core.errors import KeepsimError
from sim.io.ccsds import CcsdsFormatError, parse_ccsds_time, parse_oem, xml_message_type
from sim.io.text import ReadMessages, read_text
from sim.io.tle import (
    SGP4_ERRORS,
    TLEFormatError,
    catalogue_subset,
    parse_omm_kvn,
    parse_omm_xml,
    parse_tle,
    propagate_catalogue,
)
from sim.kernels.rotations import eme2000_to_teme_matrix, teme_to_tod_matrix

__all__ = ["ImportFileError", "ImportedState", "detect_format", "frame_to_teme_matrix",
           "hermite_interpolate", "lagrange_interpolate", "oem_state_at", "read_import"]

FORMATS = ("tle", "omm", "oem")
#: Interpolation degree used when an OEM segment does not give one (8 nodes).
DEFAULT_OEM_DEGREE = 7
_EME = ("EME2000", "J2000", "GCRF", "ICRF")


class ImportFileError(KeepsimError, ValueError):
    """A problem with one ``[[imports]]`` table: ``field`` is its key (``"file"``, ``"epoch_utc"``) or a
    path inside it (``("objects", 1)``); ``message`` says what is wrong."""

    def __init__(self, field, message: str) -> None:
        self.field = field if isinstance(field, tuple) else (field,)
        self.message = str(message)
        super().__init__(f"{'.'.join(map(str, self.field))}: {self.message}")


@dataclass(frozen=True)
class ImportedState:
    """One imported object: ``name`` (TLE name line, OBJECT_NAME; the catalogue number if empty),
    ``object_id`` (catalogue number or OBJECT_ID), ``state_eci`` (6,) m and m/s in keepsim's inertial
    frame (TEME) at ``epoch`` (datetime64[ns] UTC), and ``how`` (one line: where the state came from)."""

    name: str
    object_id: str
    state_eci: np.ndarray
    epoch: np.datetime64
    how: str


# -------------------------------------------------------------------------------------- frames

def frame_to_teme_matrix(ref_frame: str, epoch) -> np.ndarray:
    """``r_teme = M @ r_frame`` for an OEM ``REF_FRAME`` (TEME, TOD, EME2000/J2000/GCRF/ICRF); ValueError else."""
    name = str(ref_frame).strip().upper()
    if name == "TEME":
        return np.eye(3)
    if name == "TOD":
        return np.asarray(teme_to_tod_matrix(np.datetime64(epoch, "ns"))).T
    if name in _EME:
        return eme2000_to_teme_matrix(epoch)
    raise ValueError(f"REF_FRAME {ref_frame!r} is not supported (use TEME, TOD, {', '.join(_EME)})")


# -------------------------------------------------------------------------------------- interpolation

def _newton_eval(z: np.ndarray, coef: np.ndarray, x: float) -> tuple[np.ndarray, np.ndarray]:
    """Value and derivative at ``x`` of the Newton-form polynomial with nodes ``z`` (N,), coefficients (N, m)."""
    p, dp = coef[-1].copy(), np.zeros_like(coef[-1])
    for k in range(len(z) - 2, -1, -1):
        dp = dp * (x - z[k]) + p
        p = p * (x - z[k]) + coef[k]
    return p, dp


def hermite_interpolate(t_s, y, dy, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Hermite interpolation of values ``y`` (n, m) and derivatives ``dy`` (n, m) at nodes ``t_s`` (n,).

    Returns the value and derivative (m,) at ``t`` of the polynomial of degree ``2n - 1`` that matches both
    at every node: Newton divided differences on doubled nodes (Burden & Faires, *Numerical Analysis*,
    sec. 3.4, Algorithm 3.3). Times are scaled to about [-1, 1] for conditioning.
    """
    t_s = np.asarray(t_s, dtype=float)
    y, dy = np.atleast_2d(np.asarray(y, dtype=float)), np.atleast_2d(np.asarray(dy, dtype=float))
    mid, h = 0.5 * (t_s[0] + t_s[-1]), max(0.5 * (t_s[-1] - t_s[0]), 1e-300)
    x = (t_s - mid) / h
    z = np.repeat(x, 2)
    q = np.zeros((z.size, z.size, y.shape[1]))
    q[:, 0] = np.repeat(y, 2, axis=0)
    q[1::2, 1] = dy * h
    q[2::2, 1] = (q[2::2, 0] - q[1:-1:2, 0]) / (z[2::2] - z[1:-1:2])[:, None]
    for j in range(2, z.size):
        q[j:, j] = (q[j:, j - 1] - q[j - 1:-1, j - 1]) / (z[j:] - z[:-j])[:, None]
    p, dp = _newton_eval(z, q[np.arange(z.size), np.arange(z.size)], (t - mid) / h)
    return p, dp / h


def lagrange_interpolate(t_s, y, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Lagrange interpolation (degree n - 1) of ``y`` (n, m) at nodes ``t_s`` (n,): value and derivative at ``t``.

    Newton divided differences (Burden & Faires, sec. 3.3); times scaled to about [-1, 1].
    """
    t_s = np.asarray(t_s, dtype=float)
    y = np.atleast_2d(np.asarray(y, dtype=float))
    mid, h = 0.5 * (t_s[0] + t_s[-1]), max(0.5 * (t_s[-1] - t_s[0]), 1e-300)
    x = (t_s - mid) / h
    q = y.copy()
    coef = [q[0].copy()]
    for j in range(1, x.size):
        q = (q[1:] - q[:-1]) / (x[j:] - x[:-j])[:, None]
        coef.append(q[0].copy())
    p, dp = _newton_eval(x, np.array(coef), (t - mid) / h)
    return p, dp / h


def _segment_state(seg, epoch: np.datetime64) -> np.ndarray:
    """State (6,) of one OEM segment at ``epoch`` (inside its span), in the segment's frame."""
    t_ns = np.asarray(seg.t_ns, dtype=np.int64)
    dt_ns = int((np.datetime64(epoch, "ns") - np.datetime64(seg.epoch, "ns")).astype(np.int64))
    hit = np.flatnonzero(t_ns == dt_ns)
    if hit.size:
        return np.concatenate([seg.r_eci_m[hit[0]], seg.v_eci_mps[hit[0]]])
    degree = seg.interpolation_degree if seg.interpolation_degree else DEFAULT_OEM_DEGREE
    n = int(min(max(degree, 1) + 1, t_ns.size))
    k = int(np.searchsorted(t_ns, dt_ns))
    lo = int(min(max(k - n // 2, 0), t_ns.size - n))
    t_s = (t_ns[lo:lo + n] - t_ns[lo]) / 1e9
    x = (dt_ns - t_ns[lo]) / 1e9
    method = (seg.interpolation or "HERMITE").strip().upper()
    if method == "LAGRANGE":
        r, _ = lagrange_interpolate(t_s, seg.r_eci_m[lo:lo + n], x)
        v, _ = lagrange_interpolate(t_s, seg.v_eci_mps[lo:lo + n], x)
    else:
        r, v = hermite_interpolate(t_s, seg.r_eci_m[lo:lo + n], seg.v_eci_mps[lo:lo + n], x)
    return np.concatenate([r, v])


def _span(seg) -> tuple[np.datetime64, np.datetime64]:
    t = seg.times
    start, stop = t[0], t[-1]
    for key, pick in (("USEABLE_START_TIME", max), ("USEABLE_STOP_TIME", min)):
        if key in seg.metadata:
            try:
                other = parse_ccsds_time(str(seg.metadata[key]).split("[")[0])
            except ValueError:
                continue
            if key.endswith("START_TIME"):
                start = pick(start, other)
            else:
                stop = pick(stop, other)
    return start, stop


def oem_state_at(segments, epoch) -> np.ndarray:
    """TEME state (6,) of one object at ``epoch`` from its OEM segments; ValueError if no segment covers it.

    The last segment whose (usable) span contains the epoch is used; its state is rotated to TEME
    (:func:`frame_to_teme_matrix`; the rotation's own rate, ~1e-11 rad/s, is neglected in the velocity).
    """
    ep = np.datetime64(epoch, "ns")
    covering = [s for s in segments if _span(s)[0] <= ep <= _span(s)[1]]
    if not covering:
        spans = ", ".join(f"{_span(s)[0]}..{_span(s)[1]}" for s in segments)
        raise ValueError(f"{ep} is outside the ephemeris of {segments[0].object_name!r} ({spans})")
    seg = covering[-1]
    if str(seg.center_name).strip().upper() != "EARTH":
        raise ValueError(f"CENTER_NAME must be EARTH, got {seg.center_name!r}")
    m = frame_to_teme_matrix(seg.ref_frame, ep)
    x = _segment_state(seg, ep)
    return np.concatenate([m @ x[:3], m @ x[3:]])


# -------------------------------------------------------------------------------------- files

def detect_format(text: str) -> str:
    """``"oem"``, ``"omm"`` (KVN or XML) or ``"tle"`` from a file's first keyword; for XML, from its root element
    (``<oem>``, ``<omm>``, or the first message of an ``<ndm>``; another CCSDS root gives its name, e.g. ``"cdm"``)."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.strip().startswith("COMMENT")]
    head = lines[0].lstrip("\ufeff") if lines else ""
    if head.startswith("CCSDS_OEM_VERS"):
        return "oem"
    if head.startswith("<"):
        return xml_message_type(text) or "xml"
    if head.startswith("CCSDS_OMM_VERS"):
        return "omm"
    return "tle"


def _pick(labels: list[tuple[str, str]], objects, name: str) -> list[int]:
    """Indices of ``objects`` (names, ids or catalogue numbers) among ``labels`` [(name, object_id)], in order."""
    if objects is None:
        return list(range(len(labels)))
    picked = []
    for k, want in enumerate(objects):
        hit = [i for i, (nm, oid) in enumerate(labels) if want in (nm, oid) or _same_number(want, oid)]
        if not hit:
            have = ", ".join(repr(nm) for nm, _ in labels[:10])
            raise ImportFileError(("objects", k), f"no object {want!r} in {name} (it has {have})")
        picked.append(hit[0])
    return picked


_READ_MESSAGES = ReadMessages(read="{source}: {reason}",
                              encoding="{source}: not a text file (byte {byte} is not UTF-8)")


def _catalogue_states(text: str, fmt: str, name: str, epoch: np.datetime64, objects=None) -> list[ImportedState]:
    if fmt == "tle":
        cat = parse_tle(text, name)
    elif text.lstrip().startswith("<"):
        cat = parse_omm_xml(text, name)
    else:
        cat = parse_omm_kvn(text, name)
    if len(cat) == 0:
        raise ImportFileError("file", f"{name}: no element set in the file")
    keep = _pick([(cat.names[k] or cat.norad_ids[k], cat.norad_ids[k]) for k in range(len(cat))], objects, name)
    cat = catalogue_subset(cat, keep)  # filter first: an unselected decayed object is no error
    states = propagate_catalogue(cat, epoch, [0.0])
    out = []
    for k in range(len(cat)):
        label = cat.names[k] or cat.norad_ids[k]
        code = int(states.error_code[k, 0])
        if code:
            raise ImportFileError("file", f"{name}: SGP4 cannot propagate {label!r} to {epoch} (error {code}: "
                                          f"{SGP4_ERRORS.get(code, 'unknown')})")
        days = float((epoch - cat.epochs_utc[k]) / np.timedelta64(1, "s")) / 86400.0
        out.append(ImportedState(label, cat.norad_ids[k], states.state_teme_m_mps[k, 0].copy(), epoch,
                                 f"SGP4 from element epoch {cat.epochs_utc[k]} ({days:+.3f} days)"))
    return out


def _oem_states(text: str, name: str, epoch: np.datetime64, objects=None) -> list[ImportedState]:
    oem = parse_oem(text, name)
    by_object: dict[str, list] = {}
    for seg in oem.segments:
        by_object.setdefault(seg.object_name, []).append(seg)
    objs = list(by_object)
    keep = _pick([(obj, by_object[obj][0].object_id) for obj in objs], objects, name)
    out = []
    for obj in (objs[i] for i in keep):
        segs = by_object[obj]
        try:
            state = oem_state_at(segs, epoch)
        except ValueError as exc:
            raise ImportFileError("epoch_utc", f"{name}: {exc}") from None
        out.append(ImportedState(obj, segs[0].object_id, state, epoch,
                                 f"OEM {segs[0].ref_frame} interpolated at {epoch}"))
    return out


#: Longest text quoted from an import file in an error message, characters (a token, never a line).
MAX_QUOTED_CHARS = 12
_QUOTED = re.compile(r"'(?:[^'\\\n]|\\.)*'|\"(?:[^\"\\\n]|\\.)*\"")


def _scrub(message: str, text: str) -> str:
    """``message`` with every quoted piece of the file's text that is longer than :data:`MAX_QUOTED_CHARS`
    or is a whole line of the file replaced by its length: a file named by mistake (``/etc/hostname``, a
    key file) must not have its lines echoed on stderr; the offending short token stays."""
    lines = {ln.strip() for ln in text.splitlines() if ln.strip()}

    def one(m: re.Match) -> str:
        inner = m.group(0)[1:-1]
        if len(inner) > MAX_QUOTED_CHARS or inner.strip() in lines:
            return f"<{len(inner)} characters of the file, not shown>"
        return m.group(0)

    return _QUOTED.sub(one, message)


def _same_number(a: str, b: str) -> bool:
    """Catalogue numbers compare as numbers ("06251" is "6251")."""
    return a.strip().isdigit() and b.strip().isdigit() and int(a) == int(b)


def read_import(path, fmt: str | None, epoch, objects=None) -> list[ImportedState]:
    """The objects of one import file at ``epoch`` (datetime64 UTC), in file order.

    Parameters
    ----------
    path : the file. fmt : ``"tle"``, ``"omm"``, ``"oem"`` or None (from the content, :func:`detect_format`).
    objects : names or catalogue numbers / object ids to keep (in that order), or None for all.

    Raises
    ------
    ImportFileError naming ``file``, ``format``, ``epoch_utc`` or ``objects[k]``.
    """

    p = Path(path)
    text = read_text(p, p.name, _READ_MESSAGES, lambda message: ImportFileError("file", message))
    ep = np.datetime64(epoch, "ns")
    kind = fmt or detect_format(text)
    if kind not in FORMATS:
        what = f"a CCSDS {kind.upper()} is not an import format" if kind in ("cdm", "opm") else f"got {kind!r}"
        raise ImportFileError("format", f"must be one of {', '.join(FORMATS)} ({p.name}: {what})")
    try:
        if kind == "oem":
            return _oem_states(text, p.name, ep, objects)
        return _catalogue_states(text, kind, p.name, ep, objects)
    except (CcsdsFormatError, TLEFormatError) as exc:
        raise ImportFileError("file", f"{_scrub(str(exc), text)} (read as {kind.upper()})") from None
