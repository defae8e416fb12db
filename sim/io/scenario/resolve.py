"""The whole scenario file: resolve every section, expand imports, check across tables, validate policies.

:func:`resolve_scenario` turns the parsed TOML tree into a :class:`sim.io.scenario.loader.Scenario`, or ``None`` with
every problem in the collector; the public loaders are in :mod:`sim.io.scenario.loader`.
"""

from __future__ import annotations

import copy
import difflib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sim.core.errors import ConfigError
from sim.core.time import parse_epoch_utc
from sim.io.imports import ImportFileError, read_import
from sim.io.scenario.problems import Collector, field_name
from sim.io.scenario.records import Scenario, own_keys
from sim.io.scenario.tables import build_record, process
from sim.io.scenario.values import describe
from sim.io.schema import fields as S
from sim.kernels.mean_elements import MAX_ECCENTRICITY as max_e

#: ``validate_policy(kind, table) -> config``; raises :class:`sim.core.errors.ConfigError` on a bad key.
PolicyHook = Callable[[str, dict], object]


def keep_raw(kind: str, table: dict) -> object:
    return copy.deepcopy(table)



def validated_policy_configs(kind: str, tables: dict, hook: PolicyHook, errors: Collector) -> dict:
    configs = {}
    todo = list(tables.items())
    if kind != "none" and kind not in tables:
        todo.append((kind, {}))
    for name, table in todo:
        where = ("policy", name) if name in tables else ("policy", "kind")
        try:
            configs[name] = hook(name, copy.deepcopy(table))
        except ConfigError as exc:
            sub = tuple(p for p in exc.field.split(".") if p)
            path = (where + sub) if name in tables else where
            errors.add(path, exc.message, field_name(("policy", name) + sub))
        except Exception as exc:  # a hook's own bug must still not become a traceback
            errors.add(where, f"{type(exc).__name__}: {exc}", field_name(("policy", name)))
    return configs


def resolve_scenario(data: dict, source: str, base_dir: Path, hook: PolicyHook | None,
             errors: Collector) -> Scenario | None:
    hook = hook or keep_raw
    for key, value in data.items():
        if key not in S.SECTION_BY_NAME:
            what = "unknown section" if isinstance(value, dict) else "unknown key"
            near = difflib.get_close_matches(key, list(S.SECTION_BY_NAME), n=1)
            errors.add((key,), what + (f" (did you mean [{near[0]}]?)" if near else ""))
    ctx: dict[str, Any] = {"base_dir": base_dir}
    out: dict[str, Any] = {}
    for sec in S.SECTIONS:
        raw = data.get(sec.name)
        if sec.array:
            raw = [] if raw is None else raw
            if not isinstance(raw, list) or not all(isinstance(t, dict) for t in raw):
                errors.add((sec.name,), f"must be an array of tables [[{sec.name}]], got {describe(raw)}")
                out[sec.name] = None
                continue
            parent = ctx.get(sec.inherit)
            values = [process(sec, t, (sec.name, j), ctx, errors, parent)[0] for j, t in enumerate(raw)]
            ctx[sec.name] = values
            out[sec.name] = values
            continue
        if raw is None:
            if sec.required:
                errors.add((sec.name,), f"missing required section [{sec.name}]")
                continue
            if any(f.default is S.REQUIRED and not f.when for f in sec.fields):
                out[sec.name] = None
                continue
            raw = {}
        if not isinstance(raw, dict):
            errors.add((sec.name,), f"must be a table [{sec.name}], got {describe(raw)}")
            continue
        v, tables = process(sec, raw, (sec.name,), ctx, errors)
        ctx[sec.name] = v
        out[sec.name] = (v, tables)
    _expand_imports(out, ctx, errors, _fleet_room(out, errors))
    _global_checks(out, errors)
    policy_configs = {}
    if "policy" in out:
        pv, tables = out["policy"]
        kind_ok = not any(p[:2] == ("policy", "kind") for p, _, _ in errors.items)
        if pv.get("kind") is not None and kind_ok:
            policy_configs = validated_policy_configs(pv["kind"], tables, hook, errors)
    if errors.items:
        return None
    sv = out["scenario"][0]
    sv["name"] = sv["name"] or Path(source).stem or "scenario"
    kwargs = {k: sv[k] for k in own_keys(S.SCENARIO)}
    kwargs["epoch"] = parse_epoch_utc(sv["epoch_utc"])
    for sec in S.SECTIONS[1:]:
        value = out[sec.name]
        if sec.array:
            kwargs[sec.name] = tuple(build_record(sec, v) for v in value)
        elif value is None:
            kwargs[sec.name] = None
        else:
            extra = {"tables": copy.deepcopy(value[1]), "configs": policy_configs} if sec.open_tables else None
            kwargs[sec.name] = build_record(sec, value[0], extra)
    return Scenario(source_path=source, **kwargs)


def _fleet_room(out: dict, errors: Collector) -> int:
    """How many satellites the imports may add: :data:`MAX_FLEET_SATELLITES` less the shells' totals and the
    explicit satellites, checked before any file is read or any satellite built.

    Negative when the shells and the satellites alone exceed the bound; that is reported on the table that crosses
    it, with the fleet's count (not when a shell's own total is already beyond it: that is its own message).
    """
    shells = [v.get("total") or 0 for v in out.get("shells") or []]
    sats = out.get("satellites") or []
    room = S.MAX_FLEET_SATELLITES - sum(shells) - len(sats)
    if room >= 0 or max(shells, default=0) > S.MAX_FLEET_SATELLITES:
        return room
    counts = np.cumsum(shells + [1] * len(sats))
    k = int(np.searchsorted(counts, S.MAX_FLEET_SATELLITES, side="right"))
    where = ("shells", k, "total") if k < len(shells) else ("satellites", k - len(shells), "id")
    errors.add(where, f"the fleet would have {int(counts[-1]):,} satellites ({sum(shells):,} in {len(shells)} "
                      f"[[shells]], {len(sats):,} [[satellites]]): keepsim runs at most "
                      f"{S.MAX_FLEET_SATELLITES:,} satellites")
    return room


def _expand_imports(out: dict, ctx: dict, errors: Collector, room: int) -> None:
    """Replace every valid ``[[imports]]`` table by explicit Cartesian satellites (:mod:`sim.io.imports`).

    The imported satellites are appended to ``satellites`` (osculating, ``element_set = "cartesian"``, the
    import's spacecraft keys) and ``imports`` is emptied, so the resolved scenario no longer needs the file.
    Problems are reported on the import's own keys; ``imports`` stays as given then (no "no satellites" error).
    An import is refused whole when its objects do not fit in the ``room`` the fleet bound leaves (see
    :func:`_fleet_room`; not reported again when the shells and satellites alone exceed it).
    """

    tables, sats = out.get("imports"), out.get("satellites")
    if not tables or sats is None:
        return
    scenario_epoch = (out.get("scenario") or ({},))[0].get("epoch_utc")
    re_m = (ctx.get("force_model") or {}).get("re_m") or S.EARTH_RE_M
    mu = (ctx.get("force_model") or {}).get("mu_m3ps2") or S.EARTH_MU_M3PS2
    taken = {v.get("id"): ("satellites", j, "id") for j, v in enumerate(sats)}
    blank = dict.fromkeys(own_keys(S.SATELLITES))
    for j, v in enumerate(tables):
        epoch = v.get("epoch_utc") or scenario_epoch
        if epoch is None or any(p[:2] == ("imports", j) for p, _, _ in errors.items):
            continue
        try:
            states = read_import(v["file"], v.get("format"), parse_epoch_utc(epoch), v.get("objects"))
        except ImportFileError as exc:
            errors.add(("imports", j) + exc.field, exc.message)
            continue
        if len(states) > room:
            if room >= 0:
                errors.add(("imports", j, "file"), _too_many_imported(len(states), room, len(out.get("imports"))))
            continue
        room -= len(states)
        for st in states:
            sid = f"{v['id_prefix']}-{st.name}" if v.get("id_prefix") else st.name
            r, vel = st.state_eci[:3], st.state_eci[3:]
            energy = float(vel @ vel) / 2.0 - mu / float(np.linalg.norm(r))
            problem = _id_problem(sid)
            if problem is not None:
                problem = f"imported id: {problem}"
            elif sid in taken:
                problem = f"imported id {sid!r} is already used by {field_name(taken[sid])}; set id_prefix"
            elif float(np.linalg.norm(r)) - re_m < S.MIN_ALTITUDE_M:
                problem = (f"{st.name!r} is at altitude {(np.linalg.norm(r) - re_m) / 1e3:.6g} km at {epoch} "
                           f"(must be >= {S.MIN_ALTITUDE_M / 1e3:g} km)")
            elif not energy < 0.0:
                problem = f"{st.name!r} is not on a bound orbit at {epoch} (speed {np.linalg.norm(vel):.6g} m/s)"
            elif (e := S.osculating_eccentricity(r, vel, mu)) >= max_e:
                problem = (f"{st.name!r} has eccentricity {e:.6g} at {epoch}: keepsim's near-circular mean-element "
                           f"theory needs e < {max_e:g} (leave it out with objects = [...])")
            if problem:
                errors.add(("imports", j, "id_prefix" if sid in taken else "file"), problem)
                continue
            taken[sid] = ("imports", j, "file")
            sats.append({**blank, **{k: v[k] for k in own_keys(S.SPACECRAFT)}, "id": sid,
                         "elements": "osculating", "element_set": "cartesian",
                         "r_eci_m": tuple(float(x) for x in r), "v_eci_mps": tuple(float(x) for x in vel)})
    if not any(p[:1] == ("imports",) for p, _, _ in errors.items):  # consumed: now explicit satellites
        out["imports"] = []


def _too_many_imported(n_objects: int, room: int, n_imports: int) -> str:
    """The message for an import of ``n_objects`` where the fleet bound leaves ``room``."""
    return (f"{n_objects:,} objects, but the fleet has room for {room:,} more (keepsim runs at most "
            f"{S.MAX_FLEET_SATELLITES:,} satellites: shells, satellites and {n_imports} [[imports]] together); "
            "choose some with objects = [...]")


#: Longest satellite id (or id prefix), characters: ids go into table columns, CCSDS headers and file names.
MAX_ID_CHARS = 64


def _id_problem(name) -> str | None:
    """Why ``name`` cannot be a satellite id (or prefix), or None: printable text, no line breaks or control
    characters, at most :data:`MAX_ID_CHARS` characters. The value is shown escaped."""
    if not isinstance(name, str):
        return None
    if len(name) > MAX_ID_CHARS:
        return f"must be at most {MAX_ID_CHARS} characters, got {len(name)}"
    if not name.isprintable():
        return f"must be printable text without line breaks or control characters, got {name!r}"
    return None


def _global_checks(out: dict, errors: Collector) -> None:
    """Checks across tables: something to simulate, unique satellite ids and shell prefixes, one
    ``[[plane_biases]]`` entry per plane (and per slot)."""
    if out.get("shells") == [] and out.get("satellites") == [] and not out.get("imports"):
        errors.add(("shells",), "no satellites: give at least one [[shells]] or [[satellites]] table")
    for sec, key in (("satellites", "id"), ("shells", "id_prefix"), ("imports", "id_prefix"), ("faults", "sat_id")):
        for j, v in enumerate(out.get(sec) or []):
            problem = _id_problem(v.get(key)) if isinstance(v, dict) else None
            if problem is not None:
                errors.add((sec, j, key), problem)
    for sec, key in (("satellites", "id"), ("shells", "id_prefix")):
        seen: dict[str, int] = {}
        for j, v in enumerate(out.get(sec) or []):
            name = v.get(key)
            if name is not None and name in seen:
                errors.add((sec, j, key), f"duplicate {key} {name!r} (also {sec}[{seen[name]}])")
            elif name is not None:
                seen[name] = j
    seen_planes: dict[tuple, int] = {}
    for j, v in enumerate(out.get("plane_biases") or []):
        where = (v.get("shell"), v.get("plane"), v.get("slot"))
        if None in where[:2]:
            continue
        if where in seen_planes:
            what = f"shell {where[0]}, plane {where[1]}" + (f", slot {where[2]}" if where[2] is not None else "")
            errors.add(("plane_biases", j, "plane" if where[2] is None else "slot"),
                       f"duplicate entry for {what} (also plane_biases[{seen_planes[where]}])")
        else:
            seen_planes[where] = j
