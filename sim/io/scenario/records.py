"""The record types of a loaded scenario, generated from the schema: one frozen dataclass per section.

:class:`Scenario` is the whole validated file in SI units; :meth:`Scenario.resolved_dict` turns it back
into the fully resolved TOML tree. The types are public from :mod:`sim.io.scenario.loader`.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np

from sim.core.constants import EarthModel
from sim.io.schema import fields as S

_PY = {"float": float, "int": int, "bool": bool, "str": str, "epoch": str, "path": str,
       "floats": tuple, "strs": tuple}


def own_keys(sec: S.Section) -> list[str]:
    return list(dict.fromkeys(f.si_key for f in sec.fields))


def _earth_model(self) -> EarthModel:
    """The run's :class:`EarthModel` (J2 set to 0 when ``j2 = false``; zonals up to the max degree)."""
    return EarthModel(mu_m3ps2=self.mu_m3ps2, re_m=self.re_m, j2=self.j2_value if self.j2 else 0.0,
                      rotation_radps=self.earth_rotation_radps, flattening=self.flattening,
                      earth_shape=self.earth_shape).with_zonals(self.zonals_max_degree)


def _make_record(sec: S.Section, extra: list, namespace: dict | None = None) -> type:
    fields = [(k, _PY[sec.field_for(k).kind if sec.field_for(k) else "str"] | None,
               dataclasses.field(default=None)) for k in own_keys(sec)]
    doc = f"{sec.doc}\n\nAttributes (SI)\n---------------\n" + "\n".join(
        f"{f.si_key} : {f.doc}" for f in sec.fields)
    cls_name = "".join(p.capitalize() for p in sec.name.split("_"))
    cls_name = {"ForceModel": "ForceModelSpec", "Shells": "Shell", "Satellites": "Satellite", "Faults": "Fault",
                "Policy": "PolicySpec", "PlaneBiases": "PlaneBias"}.get(cls_name, cls_name)
    cls = dataclasses.make_dataclass(cls_name, fields + extra, frozen=True,
                                     namespace={"__doc__": doc, **(namespace or {})})
    cls.__module__ = "sim.io.scenario.loader"  # their public home, which re-exports them
    return cls


ForceModelSpec = _make_record(S.FORCE_MODEL, [], {"earth_model": _earth_model})
Spacecraft = _make_record(S.SPACECRAFT, [])
PolicySpec = _make_record(S.POLICY, [("tables", dict, dataclasses.field(default_factory=dict)),
                                     ("configs", dict, dataclasses.field(default_factory=dict))],
                          {"config": property(lambda self: self.configs.get(self.kind))})
RECORDS: dict[str, type] = {"force_model": ForceModelSpec, "spacecraft": Spacecraft, "policy": PolicySpec}
for _sec in S.SECTIONS[1:]:
    if _sec.name not in RECORDS:
        _extra = [("spacecraft", Spacecraft, dataclasses.field(default=None))] if _sec.inherit else []
        RECORDS[_sec.name] = _make_record(_sec, _extra)
Shell, Satellite, Fault, PlaneBias = (RECORDS[k] for k in ("shells", "satellites", "faults", "plane_biases"))
Output, Reentry, Screening, Formation = (RECORDS[k] for k in ("output", "reentry", "screening", "formation"))
ExecutionErrors, Navigation = RECORDS["execution_errors"], RECORDS["navigation"]


def _resolved_dict(self) -> dict:
    """The fully resolved scenario (defaults filled, SI keys), ready for ``tomli_w.dumps``."""
    out: dict[str, Any] = {"scenario": _plain({k: getattr(self, k) for k in own_keys(S.SCENARIO)})}
    for sec in S.SECTIONS[1:]:
        value = getattr(self, sec.name)
        if value is None or value == ():
            continue
        out[sec.name] = [_record_dict(sec, r) for r in value] if sec.array else _record_dict(sec, value)
    return out


def _plain(d: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items() if v is not None}


def _record_dict(sec: S.Section, rec) -> dict:
    d = _plain({k: getattr(rec, k) for k in own_keys(sec)})
    if sec.inherit:
        d.update(_plain({k: getattr(rec.spacecraft, k) for k in own_keys(S.SECTION_BY_NAME[sec.inherit])}))
    if sec.open_tables:
        d.update(copy.deepcopy(rec.tables))
    return d


Scenario = dataclasses.make_dataclass(
    "Scenario",
    [("source_path", str)] + [(k, Any) for k in own_keys(S.SCENARIO)] + [("epoch", np.datetime64)]
    + [(s.name, tuple if s.array else RECORDS[s.name] | None) for s in S.SECTIONS[1:]],
    frozen=True,
    namespace={"resolved_dict": _resolved_dict, "__doc__": (
        "A validated scenario in SI units.\n\n``source_path`` is the file it came from, the [scenario] keys "
        "(name, epoch_utc, duration_s, seed) are attributes, ``epoch`` is the epoch as datetime64[ns], and "
        "each other section is an attribute of its name (a tuple of records for [[arrays]], None for an "
        "absent optional section such as [formation]).")})
Scenario.__module__ = "sim.io.scenario.loader"
