"""One scenario table: validate the keys of one section's table against the schema, build its record.

:func:`process` walks a :class:`sim.io.schema.fields.Section` (conditions, defaults, SI twins, one-of groups,
checks, inherited ``[spacecraft]`` keys); :func:`build_record` turns its SI values into the section's record.
"""

from __future__ import annotations

import difflib
from typing import Any

from sim.io.scenario.problems import Collector
from sim.io.scenario.records import RECORDS, own_keys
from sim.io.scenario.values import Bad, convert_value, default
from sim.io.schema import fields as S


def _when_text(f: S.Field) -> str:
    return " and ".join(f"{k} = {' or '.join(map(repr, vs))}" for k, vs in f.when)


def _applies(f: S.Field, v: dict, bad: set) -> bool | None:
    """Whether ``f`` applies given the values so far; None when a condition key is itself invalid."""
    for key, values in f.when:
        if key in bad:
            return None
        if v.get(key) not in values:
            return False
    return True


def _unknown(errors: Collector, path: tuple, key: str, known) -> None:
    near = difflib.get_close_matches(str(key), list(known), n=1)
    errors.add(path, "unknown key" + (f" (did you mean {near[0]}?)" if near else ""))


def process(sec: S.Section, raw: dict, path: tuple, ctx: dict, errors: Collector,
             parent: dict | None = None) -> tuple[dict, dict]:
    """Validate one table of section ``sec``; return its SI values and its open sub-tables.

    ``parent`` holds the SI values of the ``inherit`` section (the defaults of the overridable keys).
    """
    if sec.prepare:
        raw = sec.prepare(raw)
    inherited = S.SECTION_BY_NAME[sec.inherit] if sec.inherit else None
    fields = sec.fields + (inherited.fields if inherited else ())
    accepted = {k for f in fields for k in f.input_keys}
    tables = {}
    for key in raw:
        if key in accepted:
            continue
        if sec.open_tables and isinstance(raw[key], dict):
            tables[key] = raw[key]
        elif key in dict(sec.removed):
            errors.add(path + (key,), dict(sec.removed)[key])
        else:
            _unknown(errors, path + (key,), key, accepted)
    groups: dict[str, list[S.Field]] = {}
    for f in fields:
        groups.setdefault(f.si_key, []).append(f)
    v: dict[str, Any] = {}
    bad: set[str] = set()
    present: dict[str, str] = {}
    applicable: set[str] = set()
    for si_key, variants in groups.items():
        v[si_key] = None
        used = [k for k in variants[0].input_keys if k in raw]
        if used:
            present[si_key] = used[0]
        states = [_applies(f, v, bad) for f in variants]
        f = next((fv for fv, st in zip(variants, states, strict=True) if st), None)
        if f is None:
            if None in states:
                bad.add(si_key)
            elif used:
                now = ", ".join(f"{k} is {v.get(k)!r}" for k, _ in variants[0].when)
                errors.add(path + (used[0],), f"only used when {' or '.join(map(_when_text, variants))}"
                           f" ({now})")
            continue
        applicable.add(si_key)
        if len(used) > 1:
            errors.add(path + (used[1],), f"give either {used[0]} or {used[1]}, not both")
            bad.add(si_key)
        elif used:
            try:
                v[si_key] = convert_value(f, used[0], raw[used[0]], ctx)
            except Bad as b:
                errors.add(path + (used[0],) + (() if b.index is None else (b.index,)), b.message)
                bad.add(si_key)
        elif inherited and f in inherited.fields:  # an invalid parent was reported there
            v[si_key] = parent.get(si_key) if parent is not None else None
        elif f.default is S.REQUIRED:
            twin = f" (or {f.si_key})" if f.si_key != f.key else ""
            why = f", needed when {_when_text(f)}" if f.when else ""
            errors.add(path + (f.key,), f"missing required key{twin}{why}")
            bad.add(si_key)
        else:
            v[si_key] = default(f, ctx)
    for keys, required in sec.one_of:
        members = [sec.field_for(k) for k in keys]
        if not any(m.si_key in applicable for m in members):
            continue
        given = [present[m.si_key] for m in members if m.si_key in present and m.si_key in applicable]
        if len(given) > 1:
            errors.add(path + (given[1],), f"give only one of {', '.join(keys)}, got {', '.join(given)}")
        elif not given and required:
            errors.add(path + (keys[0],), f"missing required key: give one of {', '.join(keys)}")
    checks = [(c, False) for c in sec.checks] + [(c, True) for c in (inherited.checks if inherited else ())]
    for check, from_parent in checks:
        for si_key, message in check(v, ctx):
            if from_parent and (si_key, message) in ctx.get("_parent_checks", set()):
                continue  # already reported on the parent section
            declared = next(f.key for f in fields if f.si_key == si_key)
            errors.add(path + (present.get(si_key, declared),), message)
            if not from_parent and sec.name in [s.inherit for s in S.SECTIONS]:
                ctx.setdefault("_parent_checks", set()).add((si_key, message))
    if sec.finish:
        sec.finish(v, ctx)
    return v, tables


def build_record(sec: S.Section, v: dict, extra: dict | None = None):
    rec = RECORDS[sec.name]
    kwargs = {k: v.get(k) for k in own_keys(sec)}
    if sec.inherit:
        parent = S.SECTION_BY_NAME[sec.inherit]
        kwargs["spacecraft"] = RECORDS[parent.name](**{k: v.get(k) for k in own_keys(parent)})
    return rec(**kwargs, **(extra or {}))
