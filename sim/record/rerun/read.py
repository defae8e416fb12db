"""Reading a keepsim Rerun recording (``.rrd``) back into tables, one per entity family.

The recording properties (``/__properties/keepsim``) hold the epoch, so that times become ``t_ns`` again;
entity paths are unescaped back into satellite ids.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
from rerun.chunk import RrdReader

from sim.core.time import parse_epoch_utc
from sim.record.rerun.schema import PROPERTY_NAME, TIMELINE, VALUE_NAMES

__all__ = ["read_rrd"]

_PART_RE = re.compile(r"(?:\\u\{[0-9A-Fa-f]+\}|\\.|[^/\\])+", re.S)
_ESCAPE_RE = re.compile(r"\\(?:u\{([0-9A-Fa-f]+)\}|(.))", re.S)
_ESCAPED = {"n": "\n", "r": "\r", "t": "\t"}


def _split_path(path: str) -> list[str]:
    """Entity path -> its unescaped parts (``/fleet/sat\\ 1/position`` -> ``['fleet', 'sat 1', 'position']``),
    undoing ``rr.escape_entity_path_part`` (``\\x``, ``\\n``, ``\\r``, ``\\t``, ``\\u{hex}``)."""
    def unescape(m: re.Match) -> str:
        return chr(int(m[1], 16)) if m[1] else _ESCAPED.get(m[2], m[2])

    return [_ESCAPE_RE.sub(unescape, part) for part in _PART_RE.findall(path)]


def _items(batch: pa.RecordBatch, name: str, width: int = 0) -> np.ndarray:
    """The flattened items of a list column: ``(items, width)``, or ``(items,)`` when ``width`` is 0."""
    flat = batch.column(name).flatten()
    if width:
        return flat.flatten().to_numpy(zero_copy_only=False).reshape(-1, width)
    return flat.to_numpy(zero_copy_only=False)


def _times(t_ns: np.ndarray, batch: pa.RecordBatch, name: str) -> np.ndarray:
    """Each item's time: the row times repeated by the rows' item counts in list column ``name``."""
    return np.repeat(t_ns, batch.column(name).value_lengths().fill_null(0).to_numpy(zero_copy_only=False))


def _ns(column: pa.Array) -> np.ndarray:
    return column.to_numpy(zero_copy_only=False).astype("datetime64[ns]").astype(np.int64)


def _decode(parts: list[str], b: pa.RecordBatch, t_ns: np.ndarray) -> tuple[str, dict] | None:
    """One chunk of a temporal entity -> (family, columns), or None for entities it does not know."""
    names = b.schema.names
    head = parts[0] if parts else ""
    if head == "fleet" and len(parts) == 3 and parts[2] == "position" and "Points3D:positions" not in names:
        if "Points3D:colors" not in names:
            return None
        return "colours", {"t_ns": _times(t_ns, b, "Points3D:colors"), "sat_id": parts[1],
                           "rgba": _items(b, "Points3D:colors")}
    if head == "fleet" and len(parts) == 3 and parts[2] == "position":
        p = _items(b, "Points3D:positions", 3)
        rgba = _items(b, "Points3D:colors") if "Points3D:colors" in names else np.zeros(len(p), np.uint32)
        # rgba 0: the entity's static colour (filled in by read_rrd)
        return "positions", {"t_ns": _times(t_ns, b, "Points3D:positions"), "sat_id": parts[1],
                             "x_km": p[:, 0], "y_km": p[:, 1], "z_km": p[:, 2], "rgba": rgba}
    if head == "fleet" and len(parts) == 3 and parts[2] == "burns":
        p = _items(b, "Points3D:positions", 3)
        return "burns", {"t_ns": _times(t_ns, b, "Points3D:positions"), "sat_id": parts[1],
                         "x_km": p[:, 0], "y_km": p[:, 1], "z_km": p[:, 2]}
    if head == "map" and len(parts) == 3 and parts[2] == "position" and "Points2D:positions" in names:
        p = _items(b, "Points2D:positions", 2)
        return "map", {"t_ns": _times(t_ns, b, "Points2D:positions"), "sat_id": parts[1], "lon_deg": p[:, 0],
                       "lat_deg": -p[:, 1]}
    if head == "fleet" and len(parts) == 3 and parts[2] == "path" and "LineStrips3D:strips" in names:
        strips = b.column("LineStrips3D:strips").flatten()
        n = strips.value_lengths().to_numpy(zero_copy_only=False)
        points = strips.flatten().flatten().to_numpy(zero_copy_only=False).reshape(-1, 3)
        p, q = points[np.cumsum(n) - 1], points[np.cumsum(n) - n]
        return "paths", {"t_ns": t_ns, "sat_id": parts[1], "x_km": p[:, 0], "y_km": p[:, 1], "z_km": p[:, 2],
                          "n_points": n, "first_x_km": q[:, 0], "first_y_km": q[:, 1], "first_z_km": q[:, 2]}
    if head == "plots" and "Scalars:scalars" in names:
        depth = 2 if parts[1] in ("dev", "formation", "focus") else 1
        family, key = "/".join(parts[1:1 + depth]), parts[1 + depth:]
        ids = ({"chief": key[0], "deputy": key[1]} if parts[1] == "formation" else
               {"line": key[0]} if parts[1] == "focus" else {"sat_id": key[0]})
        value = VALUE_NAMES.get(family, "dev_" + family[4:] if parts[1] == "dev" else "value")
        return family, {"t_ns": _times(t_ns, b, "Scalars:scalars"), **ids,
                        value: _items(b, "Scalars:scalars")}
    if head == "log" and "TextLog:text" in names:
        return "text_log", {"t_ns": _times(t_ns, b, "TextLog:text"), "entity": "/".join(parts),
                            "level": _items(b, "TextLog:level"), "text": _items(b, "TextLog:text")}
    if parts[:2] == ["formation", "rtn"] and parts[-1] == "position":
        p = _items(b, "Points3D:positions", 3)
        return "formation_rtn", {"t_ns": _times(t_ns, b, "Points3D:positions"), "chief": parts[2],
                                 "deputy": parts[3], "r_m": p[:, 0], "t_m": p[:, 1], "n_m": p[:, 2]}
    if parts[:2] == ["formation", "roe"] and "Arrows2D:vectors" in names:
        v = _items(b, "Arrows2D:vectors", 2)
        return f"formation_{parts[-1]}", {"t_ns": _times(t_ns, b, "Arrows2D:vectors"), "chief": parts[2],
                                          "deputy": parts[3], "x_m": v[:, 0], "y_m": -v[:, 1]}
    return None


def _blueprint_views(reader: RrdReader) -> pd.DataFrame:
    """The views of every blueprint in the file; ``store`` numbers the blueprints in sending order."""
    views, first_sent = [], []
    for store in reader.blueprints():
        sent = []
        for ch in reader.stream(store=store):
            b = ch.to_record_batch()
            if "log_time" in b.schema.names:
                sent.append(int(_ns(b.column("log_time")).min()))
            if "ViewBlueprint:class_identifier" in b.schema.names:
                fields = {n: b.column(f"ViewBlueprint:{n}")[0].as_py()
                          for n in ("class_identifier", "display_name", "space_origin")
                          if f"ViewBlueprint:{n}" in b.schema.names}
                views.append({"store": len(first_sent), "entity_path": ch.entity_path,
                              **{n: (v[0] if v else None) for n, v in fields.items()}})
        first_sent.append(min(sent, default=-1))
    rank = np.argsort(np.argsort(first_sent, kind="stable"), kind="stable")
    for v in views:
        v["store"] = int(rank[v["store"]])
    return pd.DataFrame(views, columns=["store", "entity_path", "class_identifier", "display_name",
                                        "space_origin"])


def read_rrd(path: str | Path) -> dict[str, pd.DataFrame]:
    """Read a recording written by this module back into tables, one per entity family.

    Returns
    -------
    dict with, where present: ``meta`` (one row: the recording properties); ``earth`` (half sizes
    ``x_km, y_km, z_km``); ``positions`` (``t_ns, sat_id, x_km, y_km, z_km, rgba``: the dense track);
    ``paths`` (the 3-D path segments: each one's newest point ``x_km, ...`` and oldest ``first_x_km, ...``);
    ``map`` (``t_ns, sat_id, lon_deg, lat_deg``); ``burns`` (``t_ns, sat_id, x_km, y_km, z_km``); one
    table per scalar family (``altitude``, ``along_track``, ``dv_cum``, ``dev/<name>``,
    ``formation/rn_sep``, ``formation/rn_limit``) with
    ``t_ns``, ``sat_id`` (or ``chief, deputy``; ``focus/<name>``: ``line``, one of ``value``, ``upper``,
    ``lower``: the chosen satellite's deviation and its box limits) and the value column in its unit (``altitude_km``,
    ``along_track_m``, ``dv_cum_mps``, ``dev_<name>``, ``rn_sep_m``, ``rn_limit_m``); ``text_log``
    (``t_ns, entity, level, text``); ``formation_rtn`` (``t_ns, chief, deputy, r_m, t_m, n_m``),
    ``formation_de`` and ``formation_di`` (``x_m, y_m``); ``blueprint`` (``store, entity_path,
    class_identifier, display_name, space_origin``). Tables are sorted by id, then time.
    """
    reader = RrdReader(Path(path))
    if not reader.recordings():
        raise ValueError(f"path: {path} holds no recording")
    chunks = [(_split_path(ch.entity_path), ch.to_record_batch()) for ch in reader.stream()]
    props = next(({n: b.column(n)[0].as_py()[0] for n in b.schema.names if not n.startswith("rerun.")}
                  for parts, b in chunks if parts == ["__properties", PROPERTY_NAME]), {})
    if "epoch_utc" not in props:
        raise ValueError(f"path: {path} has no '{PROPERTY_NAME}' properties (not written by keepsim)")
    epoch_ns = int(parse_epoch_utc(props["epoch_utc"]).astype(np.int64))
    frames: dict[str, list[pd.DataFrame]] = {}
    static_rgba = {}
    for parts, b in chunks:
        if (len(parts) == 3 and parts[0] == "fleet" and parts[2] == "position" and TIMELINE not in b.schema.names
                and "Points3D:colors" in b.schema.names):
            static_rgba[parts[1]] = int(_items(b, "Points3D:colors")[0])
        if parts == ["earth"] and "Ellipsoids3D:half_sizes" in b.schema.names:
            hs = _items(b, "Ellipsoids3D:half_sizes", 3)
            frames.setdefault("earth", []).append(pd.DataFrame(hs, columns=["x_km", "y_km", "z_km"]))
        elif TIMELINE in b.schema.names and (found := _decode(parts, b, _ns(b.column(TIMELINE)) - epoch_ns)):
            frames.setdefault(found[0], []).append(pd.DataFrame(found[1]))
    if "positions" in frames:
        for df in frames["positions"]:
            unset = df["rgba"].to_numpy() == 0
            if unset.any():
                df.loc[unset, "rgba"] = static_rgba.get(df["sat_id"].iloc[0], 0)
    if "positions" in frames and "colours" in frames:       # colour rows carry forward to later points
        pos = pd.concat(frames["positions"], ignore_index=True).sort_values("t_ns", kind="stable")
        col = pd.concat(frames.pop("colours"), ignore_index=True).sort_values("t_ns", kind="stable")
        merged = pd.merge_asof(pos, col.rename(columns={"rgba": "rgba_at"}), on="t_ns", by="sat_id")
        merged["rgba"] = np.where(merged["rgba"] == 0, merged["rgba_at"].fillna(0), merged["rgba"]).astype(np.uint32)
        frames["positions"] = [merged.drop(columns="rgba_at")]
    out = {"meta": pd.DataFrame([props])}
    for family, parts in frames.items():
        df = pd.concat(parts, ignore_index=True)
        keys = [c for c in ("sat_id", "chief", "deputy", "line", "entity", "t_ns") if c in df.columns]
        out[family] = df.sort_values(keys, kind="stable").reset_index(drop=True) if keys else df
    out["blueprint"] = _blueprint_views(reader)
    return out
