"""The policy protocol, the registry of built-in policies and the validation of their configs.

A policy decides; the engine executes. At every policy check the engine calls

    plan = policy.check(view)          # view: sim.engine.fleet.FleetView (read-only)

and executes the returned :class:`sim.engine.manoeuvres.Plan` after validating it and passing it through the
collision check. A policy may also report the deviations it tracks (written to ``samples.parquet`` as
``dev_*`` columns and used for ``time_in_box_fraction``) through ``tracked(view)``, and keep internal
state it can save and restore (``get_state`` / ``set_state``, JSON-able) so a resumed run is identical.

=====================  ===========================================================================
Input                  ``FleetView``: time, ids, status, navigation state, osculating and mean elements,
                       masses, propellant, Isp, thrust, nominal slots; ``PolicyContext`` at construction.
Output                 ``Plan``: impulses (sat_id, t_ns, dv_r/t/n_mps, kind, policy[, u_rad]) and finite burns.
Tracked                ``{"along_track_m": (n,), ...}`` and boxes ``{"along_track_m": half_width}``.
=====================  ===========================================================================

Configs are frozen dataclasses declared with :class:`sim.io.schema.types.Field` entries, the vocabulary of
every input (``kind``, default, bounds ``gt``/``ge``/``le``/``lt`` in the key's unit, ``choices``, ``length``);
keys carry their unit (``max_decay_km``) and are converted to SI once, here. Unknown keys are errors.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from sim.core.constants import EarthModel
from sim.core.errors import ConfigError
from sim.engine import FleetView, Plan
from sim.io.schema.types import Field, split_unit

#: Built-in policies: name -> "module:Class" (imported on first use).
REGISTRY: dict[str, str] = {
    "none": "policies.simple:NonePolicy",
    "deadband": "policies.simple:DeadbandPolicy",
    "absolute": "policies.keeping.absolute:AbsolutePolicy",
    "relative": "policies.keeping.relative:RelativePolicy",
    "formation": "policies.formation.policy:FormationPolicy",
    "plane_rotation": "policies.plane_rotation.policy:PlaneRotationPolicy",
}

def _convert(p: Field, value: Any) -> Any:
    suffix, factor = split_unit(p.key)[1], p.unit.to_si
    label = f" ({suffix})" if suffix else ""
    if p.kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(p.key, f"expected true or false, got {value!r}")
        return value
    if p.kind == "str":
        if not isinstance(value, str):
            raise ConfigError(p.key, f"expected a string, got {value!r}")
        if p.choices and value not in p.choices:
            raise ConfigError(p.key, f"must be one of {', '.join(map(repr, p.choices))}, got {value!r}")
        return value
    if p.kind == "float_rows":
        if not isinstance(value, list | tuple) or not value:
            raise ConfigError(p.key, f"expected a list of [{p.length} numbers] rows{label}, got {value!r}")
        one = dataclasses.replace(p, kind="floats")
        return tuple(_convert(one, row) for row in value)
    if p.kind == "floats":
        if not isinstance(value, list | tuple) or any(isinstance(v, bool) or not isinstance(v, int | float)
                                                      for v in value):
            raise ConfigError(p.key, f"expected a list of numbers{label}, got {value!r}")
        if p.length is not None and len(value) != p.length:
            raise ConfigError(p.key, f"expected {p.length} numbers{label}, got {len(value)}")
        for v in value:
            _check_range(p, float(v), label)
        return tuple(float(v) * factor for v in value)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(p.key, f"expected a number{label}, got {value!r}")
    if p.kind == "int" and not float(value).is_integer():
        raise ConfigError(p.key, f"expected an integer, got {value!r}")
    v = float(value)
    _check_range(p, v, label)
    return int(v) if p.kind == "int" else v * factor


def _check_range(p: Field, v: float, label: str) -> None:
    if not math.isfinite(v):
        raise ConfigError(p.key, f"must be finite{label}, got {v}")
    if p.gt is not None and v <= p.gt:
        raise ConfigError(p.key, f"must be > {p.gt:g}{label}, got {v:g}")
    if p.ge is not None and v < p.ge:
        raise ConfigError(p.key, f"must be >= {p.ge:g}{label}, got {v:g}")
    if p.le is not None and v > p.le:
        raise ConfigError(p.key, f"must be <= {p.le:g}{label}, got {v:g}")
    if p.lt is not None and v >= p.lt:
        raise ConfigError(p.key, f"must be < {p.lt:g}{label}, got {v:g}")


def build_config(config_class: type, params: tuple[Field, ...], table: dict | None) -> Any:
    """Validate a policy sub-table against ``params`` and build the frozen SI config.

    Accepts each key as declared or with its SI twin (``max_decay_km`` or ``max_decay_m``), not both.
    """
    table = dict(table or {})
    known = {p.key: p for p in params}
    si_twin = {p.si_key: p for p in params if p.si_key != p.key}
    values = {}
    for key, value in table.items():
        p = known.get(key) or si_twin.get(key)
        if p is None:
            raise ConfigError(key, f"unknown key (known: {', '.join(sorted(known))})")
        if p.key in table and p.si_key in table and p.si_key != p.key:
            raise ConfigError(key, f"give either {p.key} or {p.si_key}, not both")
        if key == p.si_key and p.si_key != p.key:
            f = p.unit.to_si
            twin = dataclasses.replace(p, key=p.si_key, **{b: getattr(p, b) * f for b in ("gt", "ge", "lt", "le")
                                                           if getattr(p, b) is not None})
            values[p.si_key] = _convert(twin, value)
        else:
            values[p.si_key] = _convert(p, value)
    for p in params:
        if p.si_key not in values:
            values[p.si_key] = _convert(p, p.default) if p.default is not None else None
    return config_class(**values)


@dataclass(frozen=True)
class PolicyContext:
    """What a policy knows when it is built: the run's Earth model, epoch, check cadence and seed.

    Beside the fleet's nominal slots, what some policies read of the scenario, each given explicitly:
    ``third_body`` (the run's third bodies, which the keeping planners' drift model includes),
    ``formation`` (the validated ``[formation]`` section, the formation policy's pair and targets),
    ``faults`` (the run's :class:`sim.engine.Fault` tuple: the formation policy reads its thruster outages as health
    telemetry, :meth:`sim.engine.Fault.is_outage_at`)
    and ``policy_configs`` (the validated configs of every ``[policy.<name>]`` table, e.g. the formation
    chief's ``absolute`` keeping).
    """

    earth: EarthModel
    epoch: np.datetime64
    check_interval_s: float
    seed: int
    ids: tuple[str, ...]
    group: np.ndarray
    slot: np.ndarray
    nominal_mean: np.ndarray
    atmosphere: Any = None
    third_body: tuple[str, ...] = ()
    formation: Any = None
    faults: tuple = ()
    policy_configs: dict = dataclasses.field(default_factory=dict)
    extras: dict = dataclasses.field(default_factory=dict)


@runtime_checkable
class Policy(Protocol):
    """The policy protocol (see the module docstring)."""

    name: ClassVar[str]

    def check(self, view: FleetView) -> Plan: ...


class PolicyBase:
    """Convenience base: holds config and context; no tracked deviations; stateless."""

    name: ClassVar[str] = "base"
    PARAMS: ClassVar[tuple[Field, ...]] = ()
    Config: ClassVar[type]

    def __init__(self, config: Any, context: PolicyContext) -> None:
        self.config = config
        self.context = context

    @classmethod
    def make_config(cls, table: dict | None) -> Any:
        return build_config(cls.Config, cls.PARAMS, table)

    def tracked(self, view: FleetView) -> dict[str, np.ndarray]:
        return {}

    def boxes(self) -> dict[str, float]:
        """Half-widths of the tracked deviations' boxes (same keys as :meth:`tracked`)."""
        return {}

    def get_state(self) -> dict:
        return {}

    def set_state(self, state: dict) -> None:
        return None


def is_plugin(kind: str) -> bool:
    """A ``module:Class`` plugin path rather than a registered name."""
    return kind not in REGISTRY and ":" in kind


#: Why a plugin needs ``--allow-plugin`` (the one wording of every command that refuses one).
PLUGIN_REFUSAL = ("is a plugin policy: Python code that keepsim would import and run; pass --allow-plugin to run it "
                  "(only for code you trust)")


def check_plugin_allowed(kind: str, allow_plugin: bool, field: str = "kind") -> None:
    """Refuse (:class:`ConfigError` on ``field``) a ``module:Class`` policy unless the user allowed plugins."""
    if is_plugin(kind) and not allow_plugin:
        raise ConfigError(field, f"{kind!r} {PLUGIN_REFUSAL}")


def policy_class(kind: str, allow_plugin: bool = False) -> type:
    """The class for a registered name or, with ``allow_plugin``, an explicit ``"module:Class"`` plugin path.

    A plugin is code: importing it runs it. It is imported only here, only when the caller says the user
    asked for it (``keepsim run --allow-plugin``), and only for the policy that will run.
    """
    target = REGISTRY.get(kind)
    if target is None:
        if ":" not in kind:
            raise ConfigError("kind", f"unknown policy {kind!r} (built-in: {', '.join(sorted(REGISTRY))}; "
                                      "plugins as 'module:Class')")
        check_plugin_allowed(kind, allow_plugin)
        target = kind
    module_name, _, class_name = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError("kind", f"cannot import policy module {module_name!r}: {exc}") from None
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ConfigError("kind", f"module {module_name!r} has no policy class {class_name!r}")
    if not hasattr(cls, "check"):
        raise ConfigError("kind", f"{target!r} is not a policy (no check(view) method)")
    return cls


def validate_policy_table(kind: str, table: dict | None) -> Any:
    """Hook for the scenario loader: build the config of policy ``kind`` from its sub-table.

    A ``module:Class`` plugin is not imported here (the loader calls this for every ``[policy.<name>]``
    table, and loading a scenario must not run code): its table is kept as written and validated by
    :func:`make_policy` when that plugin is the policy that runs.
    """
    if is_plugin(kind):
        return dict(table or {})
    cls = policy_class(kind)
    if hasattr(cls, "make_config"):
        return cls.make_config(table)
    return dict(table or {})


def policy_from_config(kind: str, config: Any, context: PolicyContext, allow_plugin: bool = False):
    """Instantiate policy ``kind`` with the config :func:`validate_policy_table` made of its table at load
    (``Scenario.policy.config``), without validating it again.

    A plugin (only with ``allow_plugin``) was kept as written at load: its table is validated here, now that it is
    the policy that runs. ``None`` (the loader validates no table for ``"none"``, free drift, unless one is given)
    stands for the defaults.
    """
    if config is None:
        config = validate_policy_table(kind, {})
    cls = policy_class(kind, allow_plugin=allow_plugin)
    if is_plugin(kind) and hasattr(cls, "make_config"):
        config = cls.make_config(config)
    return cls(config, context)


def make_policy(kind: str, table: dict | None, context: PolicyContext, allow_plugin: bool = False):
    """Instantiate policy ``kind`` from its raw sub-table: validate it, then :func:`policy_from_config`."""
    return policy_from_config(kind, validate_policy_table(kind, table), context, allow_plugin)
