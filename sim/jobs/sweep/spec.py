"""``--vary KEY=DIST``: the parameters a Monte Carlo sweep draws, and the scenario variants they make.

A sweep varies scenario values. Each ``--vary`` option names one key and the distribution its value is
drawn from; every sample of the sweep draws one value per key and becomes one variant of the scenario
(the resolved scenario with those values set), run once per policy with the same values and the same
seed (a paired comparison).

KEY
    a scenario key as users write it, with its section and its unit suffix
    (``spacecraft.injection_sigma_u_deg``, ``spacecraft.injection_bias_i_deg``, ``force_model.f107_sfu``,
    ``execution_errors.magnitude_sigma_frac``); the value is in that unit and converted to SI like the
    scenario loader does (:mod:`sim.io.schema.fields`). ``[spacecraft]`` keys also change every shell and
    satellite that inherits them (those whose value equals the ``[spacecraft]`` one). Array sections
    take an index (``shells[0].altitude_km``, ``plane_biases[1].injection_bias_a_m``) or, without one,
    change every entry. Policy parameters: ``policy.<name>.<key>`` (validated by the policy).
    Two shortcuts for the solar activity of NRLMSIS: ``solar_level_sfu`` sets F10.7 and its 81-day mean
    together (``solar_activity = "constant"``); ``solar_cycle_phase`` (a fraction of a cycle, 0 = solar
    minimum at the epoch, 0.5 = maximum) moves the model cycle (``solar_activity = "cycle"``).
DIST
    ``uniform(lo,hi)``, ``normal(mu,sigma)``, ``loguniform(lo,hi)`` (``0 < lo < hi``),
    ``choice(a,b,...)`` (numbers, or words for string and boolean keys), ``const(x)``.

Draws are reproducible: the value of key ``k`` in sample ``i`` comes from its own generator seeded by
``(sweep seed, i, crc32(k))``, so adding a key does not change the others' draws, and the run seed of
sample ``i`` from ``(sweep seed, i)`` (:func:`run_seed`).
"""

from __future__ import annotations

import copy
import difflib
import math
import re
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from sim.core.errors import ConfigError
from sim.io.schema import fields as S

DISTRIBUTIONS = ("uniform", "normal", "loguniform", "choice", "const")
#: Keys that are not scenario keys but set several of them (see the module docstring).
SHORTCUTS = ("solar_level_sfu", "solar_cycle_phase")
_KEY_RE = re.compile(r"^([a-z_]+)(?:\[(\d+)\])?\.([A-Za-z0-9_]+)(?:\.([A-Za-z0-9_]+))?$")
_DIST_RE = re.compile(r"^\s*([a-z]+)\s*\((.*)\)\s*$")
OPTION = "--vary"


@dataclass(frozen=True)
class Distribution:
    """One distribution of ``--vary``: ``name`` in :data:`DISTRIBUTIONS` and its arguments.

    ``args`` are floats, except for ``choice`` and ``const`` whose entries may also be strings.
    """

    name: str
    args: tuple

    @property
    def text(self) -> str:
        return f"{self.name}({','.join(_fmt(a) for a in self.args)})"

    @property
    def support(self) -> tuple:
        """Values or bounds every draw lies within (``normal`` has none: empty)."""
        return () if self.name == "normal" else self.args

    def draw(self, rng: np.random.Generator):
        """One value (a float, or an entry of ``choice``/``const`` as written)."""
        a = self.args
        if self.name == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.name == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.name == "loguniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.name == "choice":
            return a[int(rng.integers(len(a)))]
        return a[0]


def _fmt(x) -> str:
    return f"{x:.10g}" if isinstance(x, float) else str(x)


def _bad(text: str, message: str) -> ConfigError:
    return ConfigError(OPTION, f"{text}: {message}")


def _number(s: str) -> float | None:
    try:
        x = float(s)
    except ValueError:
        return None
    return x


def parse_distribution(dist: str, where: str) -> Distribution:
    """Parse ``uniform(lo,hi)`` and the others; ``where`` (``KEY=DIST``) prefixes the error messages.

    Raises
    ------
    ConfigError
        ``--vary: KEY=DIST: ...`` naming what is wrong (unknown distribution, argument count, order).
    """
    m = _DIST_RE.match(dist)
    if not m:
        raise _bad(where, f"distribution must look like name(a,b), one of {', '.join(DISTRIBUTIONS)}; "
                          f"got {dist!r}")
    name, body = m[1], m[2]
    if name not in DISTRIBUTIONS:
        near = difflib.get_close_matches(name, DISTRIBUTIONS, n=1)
        raise _bad(where, f"unknown distribution {name!r}" + (f" (did you mean {near[0]}?)" if near else "")
                   + f"; use one of {', '.join(DISTRIBUTIONS)}")
    raw = [p.strip().strip("\"'") for p in body.split(",")] if body.strip() else []
    if any(not p for p in raw):
        raise _bad(where, f"{name}: empty argument in {dist!r}")
    values = [_number(p) for p in raw]
    if name in ("choice", "const"):
        want = "at least 1" if name == "choice" else "exactly 1"
        if not raw or (name == "const" and len(raw) != 1):
            raise _bad(where, f"{name} takes {want} value, got {len(raw)}")
        args = tuple(v if v is not None else p for v, p in zip(values, raw, strict=True))
        if any(isinstance(v, float) and not math.isfinite(v) for v in args):
            raise _bad(where, f"{name}: values must be finite numbers or words, got {dist!r}")
        return Distribution(name, args)
    if len(raw) != 2:
        raise _bad(where, f"{name} takes 2 numbers, got {len(raw)}")
    if any(v is None or not math.isfinite(v) for v in values):
        raise _bad(where, f"{name} takes 2 finite numbers, got {dist!r}")
    lo, hi = values
    if name == "uniform" and not lo < hi:
        raise _bad(where, f"uniform(lo,hi) needs lo < hi, got lo = {lo:g}, hi = {hi:g}")
    if name == "loguniform" and not 0 < lo < hi:
        raise _bad(where, f"loguniform(lo,hi) needs 0 < lo < hi, got lo = {lo:g}, hi = {hi:g}")
    if name == "normal" and not hi >= 0:
        raise _bad(where, f"normal(mu,sigma) needs sigma >= 0, got {hi:g}")
    return Distribution(name, (lo, hi))


@dataclass(frozen=True)
class Vary:
    """One parsed ``--vary`` option, not yet checked against a scenario.

    ``key`` as written; ``section``/``index``/``name`` its parts (``index`` None: every entry of an
    array section; ``table`` the policy sub-table for ``policy.<table>.<name>``); ``dist`` the
    distribution of its values, in the key's unit.
    """

    key: str
    dist: Distribution
    section: str = ""
    index: int | None = None
    name: str = ""
    table: str | None = None

    @property
    def text(self) -> str:
        return f"{self.key}={self.dist.text}"

    @property
    def column(self) -> str:
        """The column of the runs table holding the drawn value (in the key's unit)."""
        return f"param.{self.key}"


def parse_vary(text: str) -> Vary:
    """Parse one ``KEY=DIST`` (syntax only; :func:`bind` checks it against a scenario)."""
    key, eq, dist = text.partition("=")
    key = key.strip()
    if not eq or not key or not dist.strip():
        raise _bad(text, "expected KEY=DIST, e.g. spacecraft.ballistic_spread_frac=uniform(0.02,0.1)")
    d = parse_distribution(dist.strip(), f"{key}={dist.strip()}")
    if key in SHORTCUTS:
        return Vary(key, d, name=key)
    m = _KEY_RE.match(key)
    if not m:
        raise _bad(text, f"KEY must be section.key, section[i].key, policy.<name>.key or one of "
                         f"{', '.join(SHORTCUTS)}; got {key!r}")
    section, index, name, sub = m[1], m[2], m[3], m[4]
    if sub is not None:
        if section != "policy" or index is not None:
            raise _bad(text, f"only policy keys have three parts (policy.<name>.key), got {key!r}")
        return Vary(key, d, "policy", None, sub, table=name)
    return Vary(key, d, section, None if index is None else int(index), name)


def parse_varies(vary: Iterable[str] | Mapping[str, str] | None) -> list[Vary]:
    """Parse every ``--vary`` (strings ``KEY=DIST``, or a mapping ``{KEY: DIST}``); keys must differ."""
    if vary is None:
        return []
    items = [f"{k}={v}" for k, v in vary.items()] if isinstance(vary, Mapping) else list(vary)
    out = [parse_vary(t) for t in items]
    seen = set()
    for v in out:
        if v.key in seen:
            raise _bad(v.text, f"{v.key} is varied twice")
        seen.add(v.key)
    return out


# -- checked against a scenario ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Bound:
    """A :class:`Vary` checked against one resolved scenario: where its values go and how they convert.

    ``targets`` are paths in the resolved dict (``("shells", 0, "altitude_m")``); ``to_si`` the factor
    from the key's unit; ``kind`` the field kind (``float``, ``int``, ``bool``, ``str``, ``raw`` for
    policy tables, ``shortcut``); ``field`` the schema field (None for policy keys and shortcuts).
    """

    vary: Vary
    targets: tuple
    to_si: float
    kind: str
    field: S.Field | None
    unit_label: str


def _range_text(f: S.Field, scale: float, label: str) -> str:
    parts = [f"{op} {_fmt(b * scale)}" for op, b in ((">", f.gt), (">=", f.ge), ("<", f.lt), ("<=", f.le))
             if b is not None]
    return "must be " + " and ".join(parts) + (f" ({label})" if label else "")


def check_value(b: Bound, value, what: str):
    """The value converted to SI (int/bool/str as the field wants), or :class:`ConfigError`."""
    v, f = b.vary, b.field
    if b.kind == "raw":
        return value
    if b.kind == "bool":
        word = str(value).lower()
        if word not in ("true", "false"):
            raise _bad(v.text, f"{what} {value!r}: {v.key} is true or false")
        return word == "true"
    if b.kind == "str":
        if not isinstance(value, str):
            raise _bad(v.text, f"{what} {_fmt(value)}: {v.key} takes words (use choice(a,b) or const(a))")
        if f is not None and f.choices and value not in f.choices:
            raise _bad(v.text, f"{what} {value!r}: {v.key} must be one of {', '.join(map(repr, f.choices))}")
        return value
    if isinstance(value, str):
        raise _bad(v.text, f"{what} {value!r}: {v.key} takes numbers")
    if b.kind == "int":
        if float(value) != int(value):
            raise _bad(v.text, f"{what} {_fmt(value)}: {v.key} is an integer (use choice(...) or const(...))")
        value = int(value)
    if b.kind == "shortcut":
        lo, hi = {"solar_level_sfu": (0.0, 1000.0)}.get(v.key, (-math.inf, math.inf))
        if not lo < value <= hi:
            raise _bad(v.text, f"{what} {_fmt(value)}: {v.key} must be in ({lo:g}, {hi:g}] (sfu)")
        return float(value)
    if f is not None and not f.admits(value * b.to_si / f.unit.to_si):
        scale = f.unit.to_si / b.to_si
        raise _bad(v.text, f"{what} {_fmt(value)} ({b.unit_label or 'no unit'}): {v.key} "
                           f"{_range_text(f, scale, b.unit_label)}")
    return value * b.to_si if b.kind == "float" else value


def _section_field(section: S.Section, name: str) -> S.Field | None:
    f = section.field_for(name)
    if f is None and section.inherit:
        f = S.SECTION_BY_NAME[section.inherit].field_for(name)
    return f


def _bind_shortcut(v: Vary, resolved: dict) -> Bound:
    fm = resolved.get("force_model", {})
    want = "constant" if v.key == "solar_level_sfu" else "cycle"
    if fm.get("atmosphere") != "nrlmsis" or fm.get("solar_activity") != want:
        raise _bad(v.text, f"{v.key} needs [force_model] atmosphere = \"nrlmsis\" with solar_activity = "
                           f"\"{want}\" (the scenario has atmosphere = {fm.get('atmosphere')!r}"
                           + (f", solar_activity = {fm['solar_activity']!r})" if "solar_activity" in fm else ")"))
    targets = ((("force_model", "f107_sfu"), ("force_model", "f107a_sfu")) if want == "constant"
               else (("force_model", "cycle_min_epoch_utc"),))
    return Bound(v, targets, 1.0, "shortcut", None, "sfu" if want == "constant" else "cycles")


def bind(v: Vary, resolved: dict) -> Bound:
    """Check a :class:`Vary` against a resolved scenario dict; its support against the key's range."""
    if v.key in SHORTCUTS:
        b = _bind_shortcut(v, resolved)
    elif v.section == "policy" and v.table is not None:
        b = Bound(v, (("policy", v.table, v.name),), 1.0, "raw", None, "")
    else:
        sec = S.SECTION_BY_NAME.get(v.section)
        if sec is None:
            near = difflib.get_close_matches(v.section, list(S.SECTION_BY_NAME), n=1)
            raise _bad(v.text, f"unknown section {v.section!r}" + (f" (did you mean {near[0]}?)" if near else ""))
        if sec.name == "scenario":
            raise _bad(v.text, "the [scenario] keys are set by the sweep (--years, --seed), not varied")
        if v.index is not None and not sec.array:
            raise _bad(v.text, f"[{sec.name}] is not an array of tables; write {sec.name}.{v.name}")
        f = _section_field(sec, v.name)
        if f is None:
            accepted = [k for g in (sec, S.SECTION_BY_NAME.get(sec.inherit or "")) if g for fl in g.fields
                        for k in fl.input_keys]
            near = difflib.get_close_matches(v.name, accepted, n=1)
            raise _bad(v.text, f"unknown key {sec.name}.{v.name}" + (f" (did you mean {near[0]}?)" if near else ""))
        if f.kind in ("epoch", "path", "floats", "strs"):
            raise _bad(v.text, f"{v.key} ({f.kind}) cannot be varied; numbers, integers, booleans and words can")
        unit = S.unit_of(v.name)
        present = resolved.get(sec.name)
        if sec.array:
            n = len(present or [])
            if n == 0:
                raise _bad(v.text, f"the scenario has no [[{sec.name}]] entries")
            if v.index is not None and v.index >= n:
                raise _bad(v.text, f"index {v.index} out of range: the scenario has {n} [[{sec.name}]] entries")
            idx = range(n) if v.index is None else (v.index,)
            targets = tuple((sec.name, i, f.si_key) for i in idx)
        else:
            targets = ((sec.name, f.si_key),)
            if sec.name == "spacecraft":  # the shells and satellites that inherit the value follow it
                old = (present or {}).get(f.si_key)
                targets += tuple((name, i, f.si_key) for name in ("shells", "satellites")
                                 for i, entry in enumerate(resolved.get(name) or []) if entry.get(f.si_key) == old)
        b = Bound(v, targets, unit.to_si, f.kind, f, unit.label)
    if v.dist.name in ("uniform", "normal", "loguniform") and b.kind in ("int", "bool", "str"):
        raise _bad(v.text, f"{v.key} is {'an integer' if b.kind == 'int' else 'a ' + b.kind} key; "
                           f"use choice(...) or const(...)")
    for x in v.dist.support:
        check_value(b, x, "value")
    if v.dist.name == "normal" and b.kind != "raw":
        check_value(b, v.dist.args[0], "mean")
    return b


# -- draws and variants -------------------------------------------------------------------------------------
def key_stream(v: Vary) -> int:
    return zlib.crc32(v.key.encode())


def draw(bound: list[Bound], sweep_seed: int, sample: int) -> dict[str, object]:
    """The values of sample ``sample`` (``{key: value in the key's unit}``), each checked against its range."""
    out = {}
    for b in bound:
        rng = np.random.default_rng(np.random.SeedSequence(sweep_seed, spawn_key=(sample, key_stream(b.vary))))
        value = b.vary.dist.draw(rng)
        check_value(b, value, f"sample {sample} drew")
        out[b.vary.key] = value
    return out


def run_seed(sweep_seed: int, sample: int) -> int:
    """The scenario seed of sample ``sample`` (31 bits), the same for every policy of the sample."""
    state = np.random.SeedSequence(sweep_seed, spawn_key=(sample,)).generate_state(1, np.uint32)
    return int(state[0]) >> 1


def _set(d: dict, path: tuple, value) -> None:
    for p in path[:-1]:
        d = d.setdefault(p, {}) if isinstance(p, str) else d[p]
    d[path[-1]] = value


def _cycle_min_epoch(resolved: dict, phase: float) -> str:
    epoch = np.datetime64(resolved["scenario"]["epoch_utc"].rstrip("Z"), "ns")
    period_ns = resolved["force_model"]["cycle_period_s"] * 1e9
    shifted = epoch - np.timedelta64(int(round((phase % 1.0) * period_ns)), "ns")
    return np.datetime_as_string(shifted.astype("datetime64[ms]"), unit="ms") + "Z"


def variant(resolved: dict, bound: list[Bound], values: Mapping[str, object]) -> dict:
    """A copy of the resolved scenario dict with the sample's values set (SI, ready for ``tomli_w``)."""
    out = copy.deepcopy(resolved)
    for b in bound:
        x = check_value(b, values[b.vary.key], "value")
        if b.vary.key == "solar_cycle_phase":
            x = _cycle_min_epoch(resolved, x)
        for path in b.targets:
            _set(out, path, x)
    return out
