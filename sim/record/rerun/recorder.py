"""Rerun recorder: streams a run's tables into a Rerun recording (a live viewer and/or an ``.rrd`` file).

Everything is sent with the columnar API (``send_columns``): one call per entity and flush, never one
call per sample. The entity layout is described in :mod:`sim.record.rerun`. Positions are sent every
``dense_step_s`` between the samples (:mod:`sim.record.rerun.dense`), continuing across flushes.

A live viewer (``spawn=True``) is started by :func:`spawn_viewer`, not ``rr.spawn``: Rerun 0.41's
``spawn`` has no bind address and the viewer's default is ``0.0.0.0`` (every interface), so keepsim runs
the ``rerun`` executable itself with ``--bind 127.0.0.1`` (or the address asked for) and connects to it.
"""

from __future__ import annotations

import os
import time
import uuid
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import rerun as rr

from sim.core.constants import DEFAULT_EARTH
from sim.core.errors import KeepsimError
from sim.core.time import gmst_rad, parse_epoch_utc
from sim.kernels.frames import relative_rtn
from sim.record.formation import formation_table
from sim.record.rerun.blueprint import build_blueprint, series_style
from sim.record.rerun.colours import (
    DE_RGBA,
    DI_RGBA,
    INACTIVE_RGBA,
    LIMIT_RGBA,
    SEPARATION_RGBA,
    PlaneBook,
    plane_angles_deg,
    plane_rgba,
)
from sim.record.rerun.dense import dense_plan, dense_track, lon_lat_deg
from sim.record.rerun.schema import (
    APPLICATION_ID,
    DEFAULT_BATCH_ROWS,
    DEFAULT_FORMATION_TRAIL_SAMPLES,
    EVENT_COLUMNS,
    FAULT_WORDS,
    FORMATION_COLUMNS,
    M_PER_KM,
    MANOEUVRE_COLUMNS,
    OK_BURN_STATUSES,
    PROPERTY_NAME,
    SAMPLE_COLUMNS,
    TIMELINE,
    RecordingMeta,
    check_ids,
    dev_title,
    entity_part,
    plotted_columns,
    require,
)

__all__ = ["RerunRecorder", "check_bind", "find_viewer", "spawn_viewer", "write_rrd"]

#: Port of the spawned viewer's gRPC server (Rerun's default).
VIEWER_PORT = 9876
#: How long to wait for a spawned viewer to listen, s.
VIEWER_START_TIMEOUT_S = 20.0


def find_viewer() -> str:
    """Path of the ``rerun`` viewer executable (on PATH, or beside the running Python); a
    :class:`sim.core.errors.KeepsimError` naming ``--spawn`` if there is none."""
    import shutil
    import sys

    exe = shutil.which("rerun")
    if exe is None:
        beside = Path(sys.executable).parent / "rerun"
        exe = str(beside) if beside.is_file() and os.access(beside, os.X_OK) else None
    if exe is None:
        raise KeepsimError("--spawn: no Rerun viewer found (the 'rerun' command is not on PATH); install the "
                           "viewer (pip install rerun-sdk) or write a recording with --rrd FILE instead")
    return exe


def _listening(host: str, port: int) -> bool:
    import socket

    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


def check_bind(bind: str):
    """The viewer's bind address as an :mod:`ipaddress` address; a :class:`sim.core.errors.KeepsimError` naming
    ``--spawn-bind`` if it is not one."""
    import ipaddress

    try:
        return ipaddress.ip_address(bind)
    except ValueError:
        raise KeepsimError(f"--spawn-bind: not an IP address: {bind!r}") from None


def spawn_viewer(executable: str | None = None, bind: str = "127.0.0.1", port: int = VIEWER_PORT) -> str:
    """Start a Rerun viewer listening on ``bind:port`` (reuse one already listening there); returns the
    gRPC URL to connect to.

    ``bind`` is ``127.0.0.1`` unless the user asks otherwise: the viewer accepts recordings from anyone who
    can reach it.
    """
    import subprocess

    ip = check_bind(bind)
    host = "127.0.0.1" if ip.is_unspecified else ("[" + bind + "]" if ip.version == 6 else bind)
    connect_host = "127.0.0.1" if ip.is_unspecified else bind
    url = f"rerun+http://{host}:{port}/proxy"
    if _listening(connect_host, port):
        return url
    exe = executable or find_viewer()
    try:
        proc = subprocess.Popen([exe, "--port", str(port), "--bind", bind, "--memory-limit", "75%"],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
    except OSError as exc:
        raise KeepsimError(f"--spawn: cannot start the Rerun viewer {exe} ({exc.strerror or exc})") from None
    deadline = time.monotonic() + VIEWER_START_TIMEOUT_S
    while not _listening(connect_host, port):
        if proc.poll() is not None:
            raise KeepsimError(f"--spawn: the Rerun viewer {exe} exited at once (exit code {proc.returncode})")
        if time.monotonic() > deadline:
            raise KeepsimError(f"--spawn: the Rerun viewer did not listen on {bind}:{port} within "
                               f"{VIEWER_START_TIMEOUT_S:g} s")
        time.sleep(0.1)
    return url


def _grouping(keys: pd.Series, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row order sorting by key (in order of first appearance), then time; the ``(groups + 1,)`` bounds
    of each key's run in that order; and the keys (str) of the runs."""
    codes, uniques = pd.factorize(keys)
    order = np.lexsort((t_ns, codes))
    bounds = np.concatenate([[0], np.flatnonzero(np.diff(codes[order])) + 1, [len(order)]])
    return order, bounds, np.asarray(uniques.astype(str))[codes[order[bounds[:-1]]]]


def _windows(tail: np.ndarray, new: np.ndarray, n: int) -> np.ndarray:
    """Trails ``(m, n, k)`` (a strided view): each of the ``m`` new rows with the ``n - 1`` rows before it
    (``tail``: earlier rows, at most ``n - 1``); where history is short the oldest point repeats."""
    pad = np.repeat((tail if len(tail) else new)[:1], n - 1 - len(tail), axis=0)
    full = np.concatenate([pad, tail, new])
    return np.lib.stride_tricks.sliding_window_view(full, n, axis=0).transpose(0, 2, 1)


_VEC3 = pa.list_(pa.field("item", pa.float32(), nullable=False), 3)
_STRIP3 = pa.list_(pa.field("item", _VEC3, nullable=False))
_VEC2 = pa.list_(pa.field("item", pa.float32(), nullable=False), 2)
_STRIP2 = pa.list_(pa.field("item", _VEC2, nullable=False))
#: Colour of the burn markers in the 3-D view and the burn plot.
BURN_RGBA = 0xFFFFFFFF
#: Screen sizes of the current-position markers (3-D, map) and the path lines, ui points.
MARKER_UI, MAP_MARKER_UI, LINE_UI = 5.0, 4.0, 1.0
#: Points of the e/i-vector tip paths (the history is thinned to this many).
TIP_POINTS = 200
#: Dense points kept per satellite to place burn markers that arrive after their samples.
RECENT_POINTS = 20_000
#: Colour of the ground-track map's graticule.
GRID_RGBA = 0x5A6478FF
TICK_RGBA = 0xD8DEE9FF
_UPPER_RGBA, _LOWER_RGBA, _VALUE_RGBA = 0xFF3030FF, 0xFF8030FF, 0x40A0FFFF


def _strips(windows: np.ndarray) -> pa.Array:
    """``(m, n, k)`` windows (k = 3 or 2) -> the Arrow array of ``m`` line strips of ``n`` points."""
    m, n, k = windows.shape
    vec, strip = (_VEC3, _STRIP3) if k == 3 else (_VEC2, _STRIP2)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(windows.reshape(-1).astype(np.float32)), type=vec)
    return pa.ListArray.from_arrays(pa.array(np.arange(m + 1, dtype=np.int32) * n), inner, type=strip)


def _map_ticks() -> tuple[np.ndarray, list[str]]:
    """Labels of the map's graticule: longitudes along 82 deg S (inside the frame), latitudes left of it."""
    lons = list(range(-180, 181, 60))
    lats = list(range(-60, 61, 30))
    xy = [(lon, 82.0) for lon in lons] + [(-194.0, -lat) for lat in lats]       # longitudes along 82 S
    text = ([f"{abs(lon)}°{'E' if lon > 0 else 'W' if lon < 0 else ''}" for lon in lons]
            + [f"{abs(lat)}°{'N' if lat > 0 else 'S' if lat < 0 else ''}" for lat in lats])
    return np.array(xy, float), text


def _graticule() -> list[np.ndarray]:
    """Map lines (x = longitude, y = -latitude, deg): the frame, the equator, meridians and parallels every 30 deg."""
    lines = [np.array([[-180, -90], [180, -90], [180, 90], [-180, 90], [-180, -90]], float)]
    lines += [np.array([[lon, -90.0], [lon, 90.0]]) for lon in range(-150, 180, 30)]
    lines += [np.array([[-180.0, -lat], [180.0, -lat]]) for lat in range(-60, 90, 30)]
    return lines


class RerunRecorder:
    """Streams a run into Rerun while the engine runs: ``start``, ``on_*`` any number of times, ``close``.

    Samples are buffered until ``batch_rows`` rows have arrived (or :meth:`flush` / :meth:`close`), then
    sent with one ``send_columns`` call per entity: each flush costs a few ``send_columns`` calls per
    satellite whatever its size, so flush rarely. Each satellite's samples must arrive in time order
    across chunks (trails continue from the previous flush). :meth:`flush_from` forwards the part files
    of a Parquet recorder instead (what ``keepsim run`` does at each checkpoint).

    Parameters
    ----------
    formation_trail_samples : samples per RTN trail line strip of each formation pair (0: no trail).
    batch_rows : buffered sample rows that trigger a flush (>= 1).
    dense_step_s : spacing of the viewer's positions between samples, s (None: the meta's
        ``dense_step_s``); see :mod:`sim.record.rerun.dense`.
    layout : the blueprint's layout (:data:`sim.record.rerun.blueprint.LAYOUTS`).
    formation_from_samples : make the rows of the meta's ``formation_pairs`` from the samples at each flush
        (what the live recorder of ``--spawn`` needs; :func:`write_rrd` sends the run's formation table
        instead), with the deputy's RTN position from the two dense tracks.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from sim.record.rerun.read import read_rrd
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "run.rrd"
    >>> rec = RerunRecorder()
    >>> rec.start({"epoch_utc": "2026-01-01T00:00:00Z", "name": "demo"}, spawn=False, rrd_path=path)
    >>> rec.on_events(pd.DataFrame({"t_ns": [0], "sat_id": [""], "kind": ["start"], "message": ["go"]}))
    >>> rec.close()
    >>> read_rrd(path)["text_log"][["t_ns", "level", "text"]].values.tolist()
    [[0, 'INFO', 'start: go']]
    """

    def __init__(self, *, formation_trail_samples: int = DEFAULT_FORMATION_TRAIL_SAMPLES,
                 batch_rows: int = DEFAULT_BATCH_ROWS, dense_step_s: float | None = None,
                 layout: str = "auto", formation_from_samples: bool = True) -> None:
        n = formation_trail_samples
        if int(n) != n or not (n == 0 or n >= 2):
            raise ValueError(f"formation_trail_samples: must be 0 (no trail) or an integer >= 2 samples, got {n}")
        if int(batch_rows) != batch_rows or batch_rows < 1:
            raise ValueError(f"batch_rows: must be an integer >= 1 row, got {batch_rows}")
        if dense_step_s is not None and not (np.isfinite(dense_step_s) and dense_step_s > 0):
            raise ValueError(f"dense_step_s: must be a finite step > 0 s or None (the meta's), got {dense_step_s}")
        self.formation_trail_samples = int(formation_trail_samples)
        self.batch_rows = int(batch_rows)
        self.dense_step_s = dense_step_s
        self.layout = layout
        self.formation_from_samples = bool(formation_from_samples)
        #: no dense points before this time (ns; None: everywhere); :func:`write_rrd` sets it from its budget
        self.dense_from_ns: int | None = None
        self._rec: rr.RecordingStream | None = None
        self._buffer: list[pd.DataFrame] = []
        self._buffered = 0
        self._planes = PlaneBook()
        self._colour: dict[str, int] = {}
        self._tails: dict[str, np.ndarray] = {}
        self._last: dict[str, tuple] = {}
        self._recent: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._pending_burns: list[pd.DataFrame] = []
        self._earth_t_ns = -(2**62)
        self._series: set[str] = set()
        self._dev_columns: list[str] = []
        self._families: list[str] = []
        self._focus: str | None = None
        self._focus_devs: list[str] = []
        self._with_burns = False
        self._with_formation = False
        self._pairs: list[tuple[str, str]] = []
        self._sats: list[str] = []
        self._trail_s = 5700.0
        self._roe_extent_m: float | None = None
        self._parts_sent: dict[str, int] = {}

    # -- life cycle --------------------------------------------------------------------------------------
    def start(self, meta: RecordingMeta | Mapping, spawn: bool = False, rrd_path: str | Path | None = None,
              *, dev_columns: Sequence[str] = (), with_formation: bool = False, viewer: str | None = None,
              bind: str = "127.0.0.1", port: int = VIEWER_PORT) -> None:
        """Open the recording: a live viewer (``spawn=True`` starts one, :func:`spawn_viewer` with the
        executable ``viewer`` listening on ``bind:port``, or the one already listening there), a file
        (``rrd_path``), or both.

        ``dev_columns`` and ``with_formation`` (or the meta's ``formation_pairs``) put those views in the first
        blueprint; otherwise the blueprint is sent again when such data first arrive.
        """
        if self._rec is not None:
            raise ValueError("start: this recorder is already started; use a new RerunRecorder per run")
        if not spawn and rrd_path is None:
            raise ValueError("start: give rrd_path (an .rrd file) and/or spawn=True (a viewer), got neither")
        m = self.meta = RecordingMeta.coerce(meta)
        self._epoch = parse_epoch_utc(m.epoch_utc)
        self._dev_columns = list(dict.fromkeys([*self._dev_columns, *dev_columns]))
        self._with_formation = bool(with_formation or m.formation_pairs)
        self._pairs += [(c, d) for c, d, _ in m.formation_pairs if (c, d) not in self._pairs]
        self._step_ns = int(round((self.dense_step_s or m.dense_step_s) * 1e9))
        self._focus = self._focus or m.focus_sat
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        self._rec = rec
        blueprint = self._blueprint()
        if spawn:
            url = spawn_viewer(viewer, bind=bind, port=port)
            sinks = [rr.GrpcSink(url)] + ([rr.FileSink(str(rrd_path))] if rrd_path is not None else [])
            rec.set_sinks(*sinks, default_blueprint=blueprint)
        else:
            rec.save(str(rrd_path), default_blueprint=blueprint)
        rec.send_recording_name(m.run_name)
        rec.send_recording_start_time_nanos(int(self._epoch.astype(np.int64)))
        rec.send_property(PROPERTY_NAME, rr.AnyValues(epoch_utc=m.epoch_utc, run_name=m.run_name,
                                                      re_m=m.re_m, flattening=m.flattening, length_unit="km"))
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        a_km = m.re_m / M_PER_KM
        rec.log("earth", rr.Ellipsoids3D(half_sizes=[[a_km, a_km, a_km * (1.0 - m.flattening)]],
                                         colors=[(60, 110, 190)],
                                         fill_mode=rr.components.FillMode.TransparentFillMajorWireframe),
                static=True)
        rec.log("map/grid", rr.LineStrips2D(_graticule(), colors=[GRID_RGBA], radii=rr.Radius.ui_points(0.5)),
                static=True)
        ticks, names = _map_ticks()
        rec.log("map/ticks", rr.Points2D(ticks, labels=names, colors=[TICK_RGBA], radii=rr.Radius.ui_points(0.1),
                                         show_labels=True), static=True)

    def flush(self) -> None:
        """Send the buffered samples now."""
        self._live()
        if self._buffer:
            df = pd.concat(self._buffer, ignore_index=True) if len(self._buffer) > 1 else self._buffer[0]
            self._buffer, self._buffered = [], 0
            self._send_samples(df)
        self._send_burns()

    def close(self) -> None:
        """Send what is buffered, flush the sinks and close them.

        A viewer that cannot be reached any more (closed by the user) gives a warning, not an error: the
        file sink, if any, is still completed.
        """
        rec = self._live()
        try:
            self.flush()
        finally:
            try:
                rec.flush()
            except RuntimeError as err:        # the gRPC sink could not deliver
                warnings.warn(f"rerun: could not flush the recording to the viewer: {err}", stacklevel=2)
            rec.disconnect()
            self._rec = None

    def flush_from(self, tables) -> None:
        """Send what a :class:`sim.record.parquet.ParquetRecorder` has written since the last call.

        Reads its part files ``<table>-<seq>.parquet`` in ``tables.parts_dir`` that this recorder has not
        sent yet (samples, manoeuvres, events), sends them and flushes. Parts removed when the run's final tables
        are committed are no longer seen: call this after its last ``flush()`` and before that commit.
        """
        self._live()
        sent = self._parts_sent
        handlers = {"samples": self.on_samples, "manoeuvres": self.on_manoeuvres, "events": self.on_events}
        for table, handle in handlers.items():
            found = Path(tables.parts_dir).glob(f"{table}-*.parquet")
            parts = {int(p.stem.rpartition("-")[2]): p for p in found}
            for seq in sorted(k for k in parts if k >= sent.get(table, 0)):
                handle(pd.read_parquet(parts[seq]))
                sent[table] = seq + 1
        self.flush()

    def _live(self) -> rr.RecordingStream:
        if self._rec is None:
            raise ValueError("recorder: not started (call start(meta, spawn=..., rrd_path=...) first)")
        return self._rec

    def _send(self, path: str, t_ns: np.ndarray, columns) -> None:
        times = self._epoch + np.asarray(t_ns, np.int64).astype("timedelta64[ns]")
        self._rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, timestamp=times)], columns=columns,
                               strict=True)

    def _blueprint(self):
        return build_blueprint(self._dev_columns, self._with_formation, families=self._families,
                               focus=self._focus, focus_devs=self._focus_devs, with_burns=self._with_burns,
                               trail_s=self._trail_s, layout=self.layout, earth_fixed=self.meta.earth_fixed,
                               pairs=self._pairs, roe_extent_m=self._roe_extent_m,
                               boxed=tuple(self.meta.boxes or ()), sats=self._sats)

    def _resend_blueprint(self) -> None:
        self._rec.send_blueprint(self._blueprint(), make_active=True, make_default=True)

    def _scalar(self, path: str, t_ns: np.ndarray, values: np.ndarray, rgba: int, name: str,
                width: float = 1.5) -> None:
        ok = np.isfinite(values)
        if not ok.any():
            return
        if path not in self._series:
            self._series.add(path)
            self._rec.log(path, series_style(rgba, name, width=width), static=True)
        self._send(path, t_ns[ok], rr.Scalars.columns(scalars=values[ok]))

    # -- samples -----------------------------------------------------------------------------------------
    def on_samples(self, df: pd.DataFrame) -> None:
        """Buffer a chunk of the samples table: ``SAMPLE_COLUMNS`` and optionally ``along_track_m``,
        ``dev_*`` and ``plane`` (int); positions in m (sent in km)."""
        self._live()
        require(df, SAMPLE_COLUMNS, "samples")
        check_ids(df, ("sat_id",), "samples")
        if pd.api.types.is_numeric_dtype(df["status"]):
            raise ValueError("samples.status: expected status names ('active', 'reentered', ...), got "
                             f"numbers ({df['status'].iloc[0]!r}, ...); map the codes to names first")
        if len(df):
            self._buffer.append(df)
            self._buffered += len(df)
            if self._buffered >= self.batch_rows:
                self.flush()

    def _send_samples(self, df: pd.DataFrame) -> None:
        order, bounds, sats = _grouping(df["sat_id"], df["t_ns"].to_numpy(np.int64))
        t_ns = df["t_ns"].to_numpy(np.int64)[order]
        states = df[["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]].to_numpy(float)[order]
        active = (df["status"] == "active").to_numpy(bool)[order]
        families, devs = plotted_columns(df.columns)
        values = [(fam, df[c].to_numpy(float)[order] * scale) for c, fam, scale in families]
        if self._announce(df, order, bounds, sats):
            self._resend_blueprint()
        values += [(f"dev/{entity_part(c[4:])}", df[c].to_numpy(float)[order]) for c in devs]
        self._colour_new(order[bounds[:-1]], df, sats)
        tracks = {}
        for sid, a, b in zip(sats, bounds[:-1], bounds[1:], strict=True):
            part, rgba, t = entity_part(sid), self._colour[sid], t_ns[a:b]
            tracks[sid] = self._send_track(sid, part, rgba, t, states[a:b], active[a:b])
            for fam, v in values:
                self._scalar(f"plots/{fam}/{part}", t, v[a:b], rgba, sid)
            if sid == self._focus:
                self._send_focus(df, order[a:b], t)
        if self.formation_from_samples and self.meta.formation_pairs:
            self._send_pairs(df, tracks)

    def _send_pairs(self, df: pd.DataFrame, tracks: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
        """The formation rows of the meta's pairs from a flush of samples (:func:`sim.record.formation.
        formation_table`, the default Earth's ``mu``), the RTN position from the two dense tracks."""
        for chief, deputy, limit_m in self.meta.formation_pairs:
            if chief not in tracks or deputy not in tracks:
                continue
            table = formation_table(df, [(chief, deputy)], limit_m=limit_m)
            if not len(table):
                continue
            rtn = _rtn_of_tracks(chief, deputy, tracks[chief], tracks[deputy])
            self.on_formation(table, dense_rtn=rtn)

    def _announce(self, df: pd.DataFrame, order: np.ndarray, bounds: np.ndarray, sats: np.ndarray) -> bool:
        """Note the plot families, deviation columns and focus deviations that ``df`` brings; True if the
        blueprint must change."""
        families, devs = plotted_columns(df.columns)
        fams = [f for _, f, _ in families if f not in self._families]
        new_devs = [c for c in devs if c not in self._dev_columns]
        if self._focus is None and len(sats):
            self._focus = str(sats[0])
        focus_devs = [c for c in devs + [c for c, _, _ in families if c.endswith("along_track_m")]
                      if c not in self._focus_devs]
        if self._focus in set(sats):
            k = int(np.flatnonzero(sats == self._focus)[0])
            rows = order[bounds[k]:bounds[k + 1]]
            focus_devs = [c for c in focus_devs if np.isfinite(df[c].to_numpy(float)[rows]).any()]
        else:
            focus_devs = []
        states = df[["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]].to_numpy(float)[order]
        self._trail_s = _orbit_period_s(states[np.isfinite(states).all(axis=1)][:1])
        new_sats = [str(s) for s in sats if str(s) not in set(self._sats)]
        self._families += fams
        self._dev_columns += new_devs
        self._focus_devs += focus_devs
        self._sats += new_sats
        return bool(fams or new_devs or focus_devs or new_sats)

    def _send_track(self, sid: str, part: str, rgba: int, t: np.ndarray, states: np.ndarray,
                    active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The dense positions of one satellite (continuing from its last sample of the previous flush):
        3-D markers and path segments, the ground-track markers and segments, and the Earth's rotation;
        returns the dense times and states sent (ns, m and m/s).

        A path segment is sent only where its two points are at most one dense step apart: before the dense
        span (:func:`write_rrd`'s budget) and around gaps the samples are markers alone, no chords."""
        last = self._last.get(sid)
        if last is not None:
            t, states, active = (np.concatenate([[last[0]], t]), np.concatenate([last[1][None], states]),
                                 np.concatenate([[last[2]], active]))
        self._last[sid] = (t[-1], states[-1].copy(), active[-1])
        t_d, s_d, k = dense_track(t, states, self._step_ns, dense_from_ns=self.dense_from_ns)
        if last is not None:
            t_d, s_d, k = t_d[1:], s_d[1:], k[1:]
        ok = np.isfinite(s_d[:, :3]).all(axis=1)
        t_d, s_d, k = t_d[ok], s_d[ok], k[ok]
        if not len(t_d):
            return t_d, s_d
        old = self._recent.get(sid)
        if old is not None:                              # keep the last RECENT_POINTS for the burn markers
            self._recent[sid] = (np.concatenate([old[0], t_d])[-RECENT_POINTS:],
                                 np.concatenate([old[1], s_d[:, :3]])[-RECENT_POINTS:])
        else:
            self._recent[sid] = (t_d, s_d[:, :3])
        theta = gmst_rad(self._epoch, (t_d / 1e9))
        p_km = s_d[:, :3] / M_PER_KM
        if self.meta.earth_fixed:
            c, sn = np.cos(theta), np.sin(theta)
            p_km = np.stack([c * p_km[:, 0] + sn * p_km[:, 1], -sn * p_km[:, 0] + c * p_km[:, 1], p_km[:, 2]], 1)
        else:
            self._send_earth(t_d, theta)
        colour = self._colour_columns(sid, part, rgba, active[k])
        t_prev = np.concatenate([[self._tails.get(f"t\0{sid}", t_d[0])], t_d[:-1]])
        self._tails[f"t\0{sid}"] = t_d[-1]
        near = t_d - t_prev <= self._step_ns                 # segments only between neighbouring dense points
        near_colour = {"colors": colour["colors"][near]}
        self._send(f"fleet/{part}/position", t_d, rr.Points3D.columns(positions=p_km, **colour))
        seg = _windows(self._tails.get(f"3d\0{sid}", np.empty((0, 3))), p_km, 2)
        self._tails[f"3d\0{sid}"] = seg[-1, 1:].copy()
        if near.any():
            self._send(f"fleet/{part}/path", t_d[near], rr.LineStrips3D.columns(strips=_strips(seg[near]),
                                                                                **near_colour))
        lon, lat = lon_lat_deg(s_d[:, :3], theta)
        xy = np.stack([lon, -lat], axis=1)                  # the 2-D view's y axis points down: north is up
        self._send(f"map/{part}/position", t_d, rr.Points2D.columns(positions=xy, **colour))
        seg2 = _windows(self._tails.get(f"map\0{sid}", np.empty((0, 2))), xy, 2).copy()
        self._tails[f"map\0{sid}"] = seg2[-1, 1:].copy()
        wrap = np.abs(seg2[:, 1, 0] - seg2[:, 0, 0]) > 180.0      # across the date line: no segment
        seg2[wrap, 0] = seg2[wrap, 1]
        if near.any():
            self._send(f"map/{part}/path", t_d[near], rr.LineStrips2D.columns(strips=_strips(seg2[near]),
                                                                               **near_colour))
        return t_d, s_d

    def _colour_columns(self, sid: str, part: str, rgba: int, active: np.ndarray) -> dict:
        """The per-point colour column of a satellite's four entities (its plane colour; grey while not
        active); their marker and line sizes once, static. (A range view does not carry a colour logged at an
        earlier time forward, and a static colour would hide the grey: so one colour per point.)"""
        if sid not in self._series:
            self._series.add(sid)
            for path, arch, ui in self._track_entities(part):
                self._rec.log(path, arch.from_fields(radii=rr.Radius.ui_points(ui)), static=True)
        return {"colors": np.where(active, rgba, INACTIVE_RGBA).astype(np.uint32)}

    @staticmethod
    def _track_entities(part: str):
        return ((f"fleet/{part}/position", rr.Points3D, MARKER_UI), (f"fleet/{part}/path", rr.LineStrips3D, LINE_UI),
                (f"map/{part}/position", rr.Points2D, MAP_MARKER_UI), (f"map/{part}/path", rr.LineStrips2D, LINE_UI))

    def _send_earth(self, t_d: np.ndarray, theta: np.ndarray) -> None:
        """The Earth's rotation about +Z (GMST) at the dense times not sent yet."""
        new = t_d > self._earth_t_ns
        if not new.any():
            return
        self._earth_t_ns = int(t_d[new][-1])
        half = theta[new] / 2.0
        quat = np.stack([np.zeros_like(half), np.zeros_like(half), np.sin(half), np.cos(half)], axis=1)
        self._send("earth", t_d[new], rr.Transform3D.columns(quaternion=quat))

    def _send_focus(self, df: pd.DataFrame, rows: np.ndarray, t: np.ndarray) -> None:
        """The chosen satellite's tracked deviations with their box limits (``meta.boxes``) as lines."""
        boxes = self.meta.boxes or {}
        for c in self._focus_devs:
            if c not in df.columns:
                continue
            key = c[4:] if c.startswith("dev_") else c
            base = f"plots/focus/{entity_part(key)}"
            self._scalar(f"{base}/value", t, df[c].to_numpy(float)[rows], _VALUE_RGBA, dev_title(c), width=2.0)
            limit = boxes.get(key)
            if limit is not None:
                self._scalar(f"{base}/upper", t, np.full(len(t), float(limit)), _UPPER_RGBA, "box limit")
                if "decay" not in key:                      # a decay is one-sided: 0 .. limit
                    self._scalar(f"{base}/lower", t, np.full(len(t), -float(limit)), _UPPER_RGBA, "box limit")

    def _send_burns(self) -> None:
        """Burn markers at each burn's position (from the dense track sent last) and its delta-v."""
        if not self._pending_burns:
            return
        df = pd.concat(self._pending_burns, ignore_index=True)
        keep = []
        for sid, g in df.groupby(df["sat_id"].astype(str), sort=False):
            recent = self._recent.get(sid)
            if recent is None or sid not in self._colour:
                keep.append(g)
                continue
            t_d, r = recent
            later = g["t_ns"].to_numpy(np.int64) > t_d[-1]
            if later.any():
                keep.append(g[later])
            g = g[~later & (g["t_ns"].to_numpy(np.int64) >= t_d[0])]     # older than the history: no marker
            if not len(g):
                continue
            t_b = g["t_ns"].to_numpy(np.int64)
            idx = np.clip(np.searchsorted(t_d, t_b), 0, len(t_d) - 1)
            p = r[idx] / M_PER_KM
            if self.meta.earth_fixed:
                th = gmst_rad(self._epoch, t_d[idx] / 1e9)
                c, sn = np.cos(th), np.sin(th)
                p = np.stack([c * p[:, 0] + sn * p[:, 1], -sn * p[:, 0] + c * p[:, 1], p[:, 2]], axis=1)
            part = entity_part(sid)
            if f"fleet/{part}/burns" not in self._series:
                self._series.add(f"fleet/{part}/burns")
                self._rec.log(f"fleet/{part}/burns", rr.Points3D.from_fields(colors=[BURN_RGBA],
                                                                             radii=rr.Radius.ui_points(5.0)),
                              static=True)
            self._send(f"fleet/{part}/burns", t_b, rr.Points3D.columns(positions=p))
            self._rec.log(f"plots/burn_dv/{part}", rr.SeriesPoints(colors=[self._colour[sid]], names=[sid],
                                                                    markers=["circle"], marker_sizes=[4.0]),
                          static=True)
            self._send(f"plots/burn_dv/{part}", t_b, rr.Scalars.columns(scalars=g["dv_mps"].to_numpy(float)))
        self._pending_burns = keep
        if not self._with_burns:
            self._with_burns = True
            self._resend_blueprint()

    def _colour_new(self, rows: np.ndarray, df: pd.DataFrame, sats: np.ndarray) -> None:
        """Give each satellite seen for the first time (``rows``: its first row in ``df``) a plane colour."""
        new = np.array([s not in self._colour for s in sats], dtype=bool)
        if not new.any():
            return
        rows, sats = rows[new], sats[new]
        if "plane" in df.columns:
            planes = df["plane"].to_numpy()[rows].astype(np.int64)
        else:
            r = df[["x_m", "y_m", "z_m"]].to_numpy(float)[rows]
            v = df[["vx_mps", "vy_mps", "vz_mps"]].to_numpy(float)[rows]
            good = (np.isfinite(r).all(1) & np.isfinite(v).all(1)
                    & (np.linalg.norm(np.cross(r, v), axis=1) > 0))
            planes = np.zeros(len(rows), dtype=np.int64)
            planes[good] = self._planes.assign(*plane_angles_deg(r[good], v[good]))
        self._colour.update({sid: plane_rgba(p) for sid, p in zip(sats, planes, strict=True)})

    # -- text logs ---------------------------------------------------------------------------------------
    def on_manoeuvres(self, df: pd.DataFrame) -> None:
        """Log each burn (``MANOEUVRE_COLUMNS``) at its time under ``log/manoeuvres``."""
        self._live()
        require(df, MANOEUVRE_COLUMNS, "manoeuvres")
        if not len(df):
            return
        df = df.sort_values("t_ns", kind="stable")
        burns = df[df["status"].astype(str).str.lower().isin(OK_BURN_STATUSES) & (df["dv_mps"] > 0)]
        if len(burns):
            self._pending_burns.append(burns[["t_ns", "sat_id", "dv_mps"]].copy())   # placed by flush()
        text = [f"{r.sat_id}: {r.kind} burn {r.dv_mps:.4f} m/s (R {r.dv_r_mps:+.4f}, T {r.dv_t_mps:+.4f}, "
                f"N {r.dv_n_mps:+.4f} m/s), policy {r.policy}, {r.status}"
                for r in df.itertuples(index=False)]
        level = [rr.TextLogLevel.INFO if str(s).lower() in OK_BURN_STATUSES else rr.TextLogLevel.WARN
                 for s in df["status"]]
        self._send("log/manoeuvres", df["t_ns"].to_numpy(np.int64),
                   rr.TextLog.columns(text=text, level=level))

    def on_events(self, df: pd.DataFrame) -> None:
        """Log each event (``EVENT_COLUMNS``, optional ``level``) at its time under ``log/events``."""
        self._live()
        require(df, EVENT_COLUMNS, "events")
        if not len(df):
            return
        df = df.sort_values("t_ns", kind="stable")
        sats = df["sat_id"].fillna("").astype(str)
        text = [f"{s}: {k}: {m}" if s else f"{k}: {m}" for s, k, m in zip(sats, df["kind"], df["message"],
                                                                        strict=True)]
        if "level" in df.columns:
            level = [str(v).upper() for v in df["level"]]
        else:
            level = [rr.TextLogLevel.WARN if any(w in str(k).lower() for w in FAULT_WORDS)
                     else rr.TextLogLevel.INFO for k in df["kind"]]
        self._send("log/events", df["t_ns"].to_numpy(np.int64), rr.TextLog.columns(text=text, level=level))

    # -- formation ---------------------------------------------------------------------------------------
    def _log_axes(self, pair: str) -> None:
        """Static axes with labels: R, T, N in the RTN view; x, y with their length in the e/i view."""
        size = float(self._roe_extent_m or 1000.0)
        axes = np.eye(3) * size
        self._rec.log(f"formation/rtn/{pair}/axes", rr.Arrows3D(vectors=axes, colors=[TICK_RGBA],
                                                                labels=[f"R {size:.0f} m", f"T {size:.0f} m",
                                                                        f"N {size:.0f} m"],
                                                                radii=rr.Radius.ui_points(0.75)), static=True)
        lines = [[[-size, 0.0], [size, 0.0]], [[0.0, -size], [0.0, size]]]      # the axes, +-size
        self._rec.log(f"formation/roe/{pair}/axes", rr.LineStrips2D(lines, colors=[0x707888FF],
                                                                    radii=rr.Radius.ui_points(0.5),
                                                                    draw_order=0.5), static=True)
        self._rec.log(f"formation/roe/{pair}/axis_labels", rr.Points2D(
            [[1.15 * size, 0.0], [0.0, -1.15 * size]], labels=[f"x {size:.0f} m", f"y {size:.0f} m"],
            colors=[TICK_RGBA],
            radii=rr.Radius.ui_points(0.1), show_labels=True), static=True)

    def _send_tips(self, path: str, t: np.ndarray, vectors: np.ndarray, rgba: int) -> None:
        """The path of an arrow's tip from the start to each time: a line strip of at most ``TIP_POINTS``
        points (the history thinned evenly, the current tip always last)."""
        old = self._tails.get(path, np.empty((0, 2)))
        history = np.concatenate([old, vectors])
        self._tails[path] = history
        n0 = len(old)
        strips = []
        for k in range(len(vectors)):
            upto = n0 + k + 1
            idx = np.unique(np.linspace(0, upto - 1, min(upto, TIP_POINTS)).astype(int))
            strips.append(history[idx])
        if path not in self._series:
            self._series.add(path)
            self._rec.log(path, rr.LineStrips2D.from_fields(colors=[(rgba & 0xFFFFFF00) | 0x90],
                                                            radii=rr.Radius.ui_points(1.0)), static=True)
        self._send(path, t, rr.LineStrips2D.columns(strips=strips))

    def on_formation(self, df: pd.DataFrame, dense_rtn: pd.DataFrame | None = None) -> None:
        """Log formation geometry (``FORMATION_COLUMNS``, optional ``rn_limit_m``), entities per pair;
        ``dense_rtn`` (``t_ns, chief, deputy, r_rtn_r_m, r_rtn_t_m, r_rtn_n_m``), when given, replaces the
        table's RTN positions in the RTN view (a trail of ``formation_trail_samples`` of its points)."""
        self._live()
        require(df, FORMATION_COLUMNS, "formation")
        check_ids(df, ("chief", "deputy"), "formation")
        if not len(df):
            return
        new_pairs = [p for p in df[["chief", "deputy"]].astype(str).drop_duplicates().itertuples(index=False, name=None)
                     if p not in self._pairs]
        vec = df[["de_x_m", "de_y_m", "di_x_m", "di_y_m"]].to_numpy(float)
        size = float(np.nanmax(np.hypot(vec[:, 0::2], vec[:, 1::2]))) if np.isfinite(vec).any() else 0.0
        framed = self._roe_extent_m is None and size > 0
        if framed:
            self._roe_extent_m = size
        if not self._with_formation or new_pairs or framed:
            self._with_formation = True
            self._pairs += new_pairs
            self._resend_blueprint()
        t_ns = df["t_ns"].to_numpy(np.int64)
        rtn = df[["r_rtn_r_m", "r_rtn_t_m", "r_rtn_n_m"]].to_numpy(float)
        de, di = df[["de_x_m", "de_y_m"]].to_numpy(float), df[["di_x_m", "di_y_m"]].to_numpy(float)
        sep = df["rn_sep_m"].to_numpy(float)
        limit = (df["rn_limit_m"].to_numpy(float) if "rn_limit_m" in df.columns
                 else np.full(len(df), np.nan if self.meta.rn_limit_m is None else self.meta.rn_limit_m))
        order, bounds, pairs = _grouping(df["chief"].astype(str) + "\0" + df["deputy"].astype(str), t_ns)
        for key, a, b in zip(pairs, bounds[:-1], bounds[1:], strict=True):
            g, (chief, deputy) = order[a:b], key.split("\0")
            pair, t = f"{entity_part(chief)}/{entity_part(deputy)}", t_ns[g]
            t_p, p_rtn = t, rtn[g]
            if dense_rtn is not None:
                d = dense_rtn[(dense_rtn["chief"] == chief) & (dense_rtn["deputy"] == deputy)]
                if len(d):
                    t_p = d["t_ns"].to_numpy(np.int64)
                    p_rtn = d[["r_rtn_r_m", "r_rtn_t_m", "r_rtn_n_m"]].to_numpy(float)
            if f"formation/rtn/{pair}/position" not in self._series:        # the deputy now: a marker
                self._series.add(f"formation/rtn/{pair}/position")
                self._rec.log(f"formation/rtn/{pair}/position",
                              rr.Points3D.from_fields(radii=rr.Radius.ui_points(MARKER_UI), labels=[deputy]),
                              static=True)
            self._send(f"formation/rtn/{pair}/position", t_p,
                       rr.Points3D.columns(positions=p_rtn, colors=np.full(len(t_p), DI_RGBA, np.uint32)))
            if self.formation_trail_samples:
                tail = self._tails.get(f"formation\0{key}", np.empty((0, 3)))
                windows = _windows(tail, p_rtn, self.formation_trail_samples)
                self._tails[f"formation\0{key}"] = windows[-1, 1:].copy()
                self._send(f"formation/rtn/{pair}/trail", t_p, rr.LineStrips3D.columns(strips=_strips(windows)))
                if f"formation/rtn/{pair}/trail" not in self._series:
                    self._series.add(f"formation/rtn/{pair}/trail")
                    self._rec.log(f"formation/rtn/{pair}/trail", rr.LineStrips3D.from_fields(
                        colors=[0x8090A0FF], radii=rr.Radius.ui_points(1.0)), static=True)
                    self._rec.log(f"formation/rtn/{pair}/chief", rr.Points3D([[0.0, 0.0, 0.0]], colors=[0xFFFFFFFF],
                                                                             radii=rr.Radius.ui_points(6.0),
                                                                             labels=[chief]), static=True)
                    self._log_axes(pair)
            for kind, vectors, rgba, order in (("de", de[g], DE_RGBA, 2.0), ("di", di[g], DI_RGBA, 1.0)):
                path = f"formation/roe/{pair}/{kind}"
                if path not in self._series:
                    self._series.add(path)
                    self._rec.log(path, rr.Arrows2D.from_fields(colors=[rgba], radii=rr.Radius.ui_points(
                        3.0 if kind == "de" else 2.0), draw_order=order), static=True)
                vectors = vectors * np.array([1.0, -1.0])       # the 2-D view's y axis points down: +y is up
                self._send(path, t, rr.Arrows2D.columns(vectors=vectors))
                self._send_tips(f"formation/roe/{pair}/{kind}_tips", t, vectors, rgba)
            name = f"{chief}/{deputy}"
            self._scalar(f"plots/formation/rn_sep/{pair}", t, sep[g], SEPARATION_RGBA, name)
            self._scalar(f"plots/formation/rn_limit/{pair}", t, limit[g], LIMIT_RGBA, f"limit {name}")


def _orbit_period_s(state: np.ndarray) -> float:
    """The Keplerian period of the first state (1, 6), s; 5,700 s (LEO) when there is none."""

    if not len(state):
        return 5700.0
    r, v2 = np.linalg.norm(state[0, :3]), float(state[0, 3:] @ state[0, 3:])
    inv_a = 2.0 / r - v2 / DEFAULT_EARTH.mu_m3ps2
    return float(2 * np.pi * np.sqrt(inv_a**-3 / DEFAULT_EARTH.mu_m3ps2)) if inv_a > 0 else 5700.0


def write_rrd(path: str | Path, samples: pd.DataFrame, manoeuvres: pd.DataFrame, events: pd.DataFrame,
              meta: RecordingMeta | Mapping, formation: pd.DataFrame | None = None, *,
              layout: str = "auto", dense_step_s: float | None = None) -> None:
    """Write a whole run's tables to the recording file ``path`` (``.rrd``); layout in :mod:`sim.record.rerun`.

    Parameters
    ----------
    samples, manoeuvres, events : the run's tables (``SAMPLE_COLUMNS``, ``MANOEUVRE_COLUMNS``,
        ``EVENT_COLUMNS``); positions in m, times in int64 ns since ``meta.epoch_utc``.
    meta : a :class:`RecordingMeta` or a mapping with its fields.
    formation : optional pair table (``FORMATION_COLUMNS``); the deputy's RTN position is drawn from the
        dense tracks of the two satellites when both are in ``samples``.
    layout : the blueprint's layout (:data:`sim.record.rerun.blueprint.LAYOUTS`).
    dense_step_s : the viewer's position step, s (None: the meta's, coarsened by
        :func:`sim.record.rerun.dense.dense_step_s` to stay within its point budget).
    """
    require(samples, SAMPLE_COLUMNS, "samples")
    require(manoeuvres, MANOEUVRE_COLUMNS, "manoeuvres")
    require(events, EVENT_COLUMNS, "events")
    if formation is not None:
        require(formation, FORMATION_COLUMNS, "formation")
    m = RecordingMeta.coerce(meta)
    dense_from_ns = None
    if dense_step_s is None and len(samples):
        t_end = int(samples["t_ns"].max())
        span_s = (t_end - int(samples["t_ns"].min())) / 1e9
        dense_step_s, dense_span_s = dense_plan(samples["sat_id"].nunique(), span_s, m.dense_step_s)
        if dense_span_s < span_s:
            dense_from_ns = t_end - int(dense_span_s * 1e9)
    rec = RerunRecorder(batch_rows=max(len(samples), 1), dense_step_s=dense_step_s, layout=layout,
                        formation_from_samples=formation is None)
    rec.dense_from_ns = dense_from_ns
    # everything known up front goes into the first blueprint (no blueprint sent twice)
    rec._focus = m.focus_sat
    order, bounds, sats = _grouping(samples["sat_id"], samples["t_ns"].to_numpy(np.int64))
    rec._announce(samples, order, bounds, sats)
    ok = manoeuvres["status"].astype(str).str.lower().isin(OK_BURN_STATUSES) & (manoeuvres["dv_mps"] > 0)
    rec._with_burns = bool(ok.any())
    if formation is not None:
        rec._pairs = list(formation[["chief", "deputy"]].astype(str).drop_duplicates()
                          .itertuples(index=False, name=None))
        vec = formation[["de_x_m", "de_y_m", "di_x_m", "di_y_m"]].to_numpy(float)
        if np.isfinite(vec).any():
            rec._roe_extent_m = float(np.nanmax(np.hypot(vec[:, 0::2], vec[:, 1::2]))) or None
    rec.start(m, spawn=False, rrd_path=path, with_formation=formation is not None)
    try:
        rec.on_samples(samples)
        rec.flush()
        rec.on_manoeuvres(manoeuvres)
        rec.on_events(events)
        if formation is not None:
            rec.on_formation(formation, dense_rtn=_dense_rtn(samples, formation, rec._step_ns, dense_from_ns))
    finally:
        rec.close()



def _rtn_of_tracks(chief: str, deputy: str, chief_track: tuple[np.ndarray, np.ndarray],
                   deputy_track: tuple[np.ndarray, np.ndarray]) -> pd.DataFrame | None:
    """The deputy's RTN position (``t_ns, chief, deputy, r_rtn_*_m``) at the dense times ``(t_ns (m,),
    state (m, 6))`` that the two tracks share (their errors are nearly common: the difference is good to
    metres); None when they share none."""
    (t_c, s_c), (t_d, s_d) = chief_track, deputy_track
    t, i_c, i_d = np.intersect1d(t_c, t_d, assume_unique=True, return_indices=True)
    good = np.isfinite(s_c[i_c]).all(axis=1) & np.isfinite(s_d[i_d]).all(axis=1)
    if not good.any():
        return None
    rel = relative_rtn(s_c[i_c[good]], s_d[i_d[good]])
    return pd.DataFrame({"t_ns": t[good].astype(np.int64), "chief": chief, "deputy": deputy,
                         "r_rtn_r_m": rel[:, 0], "r_rtn_t_m": rel[:, 1], "r_rtn_n_m": rel[:, 2]})


def _dense_rtn(samples: pd.DataFrame, formation: pd.DataFrame, step_ns: int,
               dense_from_ns: int | None) -> pd.DataFrame | None:
    """The deputy's RTN position (``t_ns, chief, deputy, r_rtn_*_m``) at the dense times of both satellites
    of each pair (:func:`_rtn_of_tracks`)."""

    cols = ["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]
    out = []
    pairs = formation[["chief", "deputy"]].astype(str).drop_duplicates().itertuples(index=False)
    for chief, deputy in pairs:
        tracks = []
        for sid in (chief, deputy):
            g = samples[samples["sat_id"].astype(str) == sid].drop_duplicates("t_ns").sort_values("t_ns")
            if g.empty:
                return None
            t_d, s_d, _ = dense_track(g["t_ns"].to_numpy(np.int64), g[cols].to_numpy(float), step_ns,
                                      dense_from_ns=dense_from_ns)
            tracks.append((t_d, s_d))
        rtn = _rtn_of_tracks(chief, deputy, *tracks)
        if rtn is not None:
            out.append(rtn)
    return pd.concat(out, ignore_index=True) if out else None
