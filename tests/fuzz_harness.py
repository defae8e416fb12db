"""Fuzzing keepsim's input readers: mutated scenario TOML, ``propagate`` JSON, ``pc`` case JSON, ``revisit`` TOML.

Four targets, each a ``check_<target>(data: bytes, workdir) -> Outcome`` and a hypothesis strategy of
mutated inputs (:data:`STRATEGIES`):

- ``scenario``: the bundled scenarios and ``tests/scenarios_ok`` (plus one with ``[[imports]]`` of a TLE and
  an OEM file) go through :func:`sim.jobs.run.load_run_scenario` and :func:`sim.jobs.assemble.build_setup`;
- ``propagate``: ``keepsim propagate IN.json --out OUT.csv`` through :func:`sim.jobs.cli.main`, in-process; the
  numerical propagation itself is replaced by a stub returning the initial states (the fuzz is about input
  handling; ``real_propagation=True`` runs the integrator on small jobs);
- ``pc``: ``keepsim pc CASE.json`` through :func:`sim.jobs.cli.main` (Foster, Chan, Monte Carlo cases);
- ``revisit``: ``keepsim revisit CASE.toml`` through :func:`sim.jobs.cli.main` with the planning job replaced by
  :func:`sim.jobs.revisit.load_case` (the case reader is what is fuzzed).

Mutations: structural ones on the decoded document (delete, duplicate, retype, garble or re-unit a key,
NaN/inf/huge/tiny numbers, a table replaced by a scalar or emptied) and textual ones on the bytes (truncate,
insert random bytes, delete/duplicate/swap lines, flip a character).

The oracle. For the CLI targets: :func:`sim.jobs.cli.main` returns 0 or 2 (1, an internal error, or any exception
escaping ``main`` is a failure) and on 2 stderr is exactly one line ``keepsim <cmd>: <src>: <field>: <message>``
whose field starts with a key of the format (or a key of the input, for an "unknown field" error); a syntax
error may instead name the line (``<src>:<line>: invalid JSON: ...``), and a document that is not a JSON object
the file only. For the TOML targets (scenario and
revisit) a rejection is a :class:`sim.core.errors.ScenarioError` with *every* problem on its own line, each
``<src>:<line>: <field>: <message>`` (the loaders report all problems at once, one per line). An accepted
scenario must build a fleet with finite states, masses and drag coefficients and a positive sample step,
check interval and duration (no silent garbage). Every input has a time limit (:data:`TIME_LIMIT_S`).
Failures already reported and outside the input-validation code are classed ``KNOWN`` (:data:`KNOWN_ISSUES`).

Three more targets (:data:`LIFECYCLE_TARGETS`, :func:`lifecycle_strategies`) cover the run directory:
``outpath`` gives every output option (``run --out/--rrd``, ``screen --out``, ``replay --rrd``, ``compare --out``,
``propagate --out``) every kind of path (new, a file, a directory, a FIFO, symbolic links, a path under a file, a
foreign non-empty directory, empty): a good one must reach the work, a bad one must be refused before it (exit 2,
one line naming the option or path) with what was there unchanged. ``nested`` puts arrays or tables nested up to
30,000 deep into the inputs of the four readers, under their own oracles. ``finalize`` kills a small run at a
named step (``KEEPSIM_FAULT_AT``, finalisation included; sometimes its resume too, sometimes by SIGTERM) and
resumes: exit 0 with the tables of an uninterrupted run, or exit 2 with one clear line; anything else is FAIL.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import io
import json
import math
import os
import re
import shutil
import signal
import time
import tomllib
import traceback
from pathlib import Path
from unittest import mock

import numpy as np
import tomli_w
from hypothesis import strategies as st

from tests.scenarios import import_scenario_head, small_scenario

ROOT = Path(__file__).resolve().parent.parent
TIME_LIMIT_S = 30.0
TARGETS = ("scenario", "propagate", "pc", "revisit")


#: Failures already reported, outside the input-validation code: ``(target, regex on the detail, regex on the
#: input, what)``. An outcome matching one is ``KNOWN`` (counted and reported, not failed); remove an entry once
#: it is fixed.
KNOWN_ISSUES: tuple = (
)


@dataclasses.dataclass(frozen=True)
class Outcome:
    """``status``: ``accepted``, ``rejected`` (a proper message) or ``FAIL``; ``detail``: the message or why."""

    target: str
    status: str
    detail: str
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        """Not a new failure (``KNOWN`` ones are reported separately)."""
        return self.status != "FAIL"


class _TimeLimit(BaseException):
    """Raised by the alarm when one input takes longer than :data:`TIME_LIMIT_S` (not an ``Exception``)."""


class _TooBig(BaseException):
    """A valid propagate job too large to run inside the fuzz (not an ``Exception``: passes ``main``)."""


@contextlib.contextmanager
def _time_limit(seconds: float):
    if seconds is None or not hasattr(signal, "setitimer"):
        yield
        return

    def _alarm(signum, frame):
        raise _TimeLimit()

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


# ============================================================================================ base inputs

def scenario_bases(workdir: Path) -> dict[str, str]:
    """Base scenario texts by name; support files (TLE, OEM) are written to ``workdir``."""
    out = {}
    for folder in (ROOT / "constellations" / "scenarios", ROOT / "tests" / "scenarios_ok"):
        for p in folder.iterdir():  # files the scenarios name (catalogues, solar-activity tables)
            if p.is_file() and p.suffix != ".toml":
                shutil.copy(p, Path(workdir) / p.name)
    for p in sorted((ROOT / "constellations" / "scenarios").glob("*.toml")):
        if not p.stem.startswith("revisit"):
            out[p.name] = p.read_text()
    for p in sorted((ROOT / "tests" / "scenarios_ok").glob("*.toml")):
        out[p.name] = p.read_text()
    everything = tomllib.loads(out.get("sso_msis_everything.toml", "")) if "sso_msis_everything.toml" in out else {}
    if everything:  # its [policy] names a module that does not exist; a runnable variant reaches build_setup
        everything["policy"] = {"kind": "none"}
        for fault, sat in zip(everything.get("faults", []), ("SSO-P1-S01", "STAR-P1-S03"), strict=False):
            fault["sat_id"] = sat  # the file's fault ids name no satellite of its shells
        out["everything_no_policy.toml"] = tomli_w.dumps(everything)
    shutil.copy(ROOT / "tests" / "reference" / "tle" / "two_objects.3le", workdir / "two_objects.3le")
    _write_oem(workdir / "states.oem")
    out["imports.toml"] = IMPORTS_SCENARIO
    return out


IMPORTS_SCENARIO = import_scenario_head("2006-06-26T00:00:00Z", duration_days=2.0) + """
[[imports]]
file = "two_objects.3le"
objects = ["DELTA 1 DEB"]
id_prefix = "TLE"

[[imports]]
file = "states.oem"
format = "oem"
epoch_utc = "2006-06-26T00:02:30Z"
mass_kg = 50.0
"""


def _write_oem(path: Path) -> None:
    from sim.core.constants import EARTH_MU_M3PS2, EARTH_RE_M
    from sim.io.ccsds import OemSegment, write_oem
    from sim.kernels.elements import keplerian_to_cartesian

    a = EARTH_RE_M + 600e3
    n = math.sqrt(EARTH_MU_M3PS2 / a**3)
    t = np.arange(0.0, 900.0, 60.0)
    x = keplerian_to_cartesian(np.array([[a, 0.001, 1.0, 0.2, 0.3, n * tk] for tk in t]), EARTH_MU_M3PS2)
    ep = np.datetime64("2006-06-26T00:00:00", "ns")
    write_oem(path, [OemSegment("OEMSAT", "2006-001A", ep, (t * 1e9).astype(np.int64), x[:, :3], x[:, 3:],
                                ref_frame="EME2000")], creation_date=ep)


def propagate_bases() -> dict[str, dict]:
    from sim.core.constants import EarthModel
    from sim.kernels.elements import keplerian_to_cartesian

    earth = EarthModel()
    kep = np.array([[earth.re_m + 700e3 + 10e3 * k, 0.001, np.deg2rad(98.19), 0.1 * k, 0.0, 0.2 * k] for k in range(2)])
    x = keplerian_to_cartesian(kep, earth.mu_m3ps2)
    sats = [{"id": chr(65 + k), "r_eci_m": x[k, :3].tolist(), "v_eci_mps": x[k, 3:].tolist(), "mass_kg": 100.0,
             "drag_area_m2": 1.0, "cd": 2.2} for k in range(2)]
    fm = {"mu_m3ps2": 3.986004418e14, "re_m": 6378137.0, "j2": 1.08262668e-3, "earth_rotation_radps": 7.292115e-5,
          "earth_shape": "sphere", "drag": {"atmosphere": {"model": "exponential", "rho0_kgpm3": 3.614e-13,
                                                           "h0_m": 700000.0, "scale_height_m": 88667.0}}}
    drag = {"epoch_utc": "2024-01-01T00:00:00Z", "duration_s": 600.0, "output_step_s": 60.0, "force_model": fm,
            "satellites": sats}
    nodrag = copy.deepcopy(drag)
    nodrag["force_model"].update(drag=None, j3=-2.5e-6, flattening=0.00335, tol=1e-12, earth_shape="ellipsoid")
    for s in nodrag["satellites"]:
        del s["cd"]
    vallado = copy.deepcopy(drag)
    vallado["force_model"]["drag"] = {"atmosphere": {"model": "vallado"}}
    return {"drag.json": drag, "nodrag.json": nodrag, "vallado.json": vallado}


def pc_bases() -> dict[str, dict]:
    base = {"r1_m": [7.0e6, 0.0, 0.0], "v1_mps": [0.0, 7.5e3, 0.0], "cov1_m2": np.diag([1e4, 4e4, 1e4]).tolist(),
            "r2_m": [7.0e6, 0.0, 60.0], "v2_mps": [0.0, 0.0, 7.5e3], "cov2_m2": np.eye(6).tolist(), "hbr_m": 20.0}
    return {"foster.json": base, "chan.json": {**base, "method": "chan", "cov_frame": "rtn"},
            "mc.json": {**base, "method": "montecarlo", "n_samples": 2000, "seed": 7, "id": "x"}}


def revisit_bases() -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted((ROOT / "constellations" / "scenarios").glob("revisit_*.toml"))}


# ============================================================================================ mutations

SPECIAL_NUMBERS = (math.nan, math.inf, -math.inf, 0, -1, -0.0, 1e308, -1e308, 5e-324, 1e-300, 1e-12, 0.5,
                   2**31, 2**53 + 1, 2**63 - 1, 2**63, 2**64, 10**30, -(2**63), 10**400, 1e20, -1e-9)
EDGE_STRINGS = ("", " ", "none", "km", "mean", "tle", "oem", "2026-13-45T00:00:00Z", "2026-01-01T00:00:00Z",
                "2026-01-01T00:00:00+01:00", "9999-01-01T00:00:00Z", "1600-01-01T00:00:00Z", "2262-04-12T00:00:00Z",
                "2026-02-30", "nan", "1e999", "two_objects.3le", "states.oem", "/", "..")
UNIT_SWAPS = (("_km", "_m"), ("_m", "_km"), ("_deg", "_rad"), ("_rad", "_deg"), ("_s", "_days"), ("_days", "_h"),
              ("_kg", ""), ("_mps", "_kmps"), ("_utc", ""))


def _scalars(toml: bool):
    base = [st.sampled_from(SPECIAL_NUMBERS), st.integers(-1000, 100_000), st.floats(allow_nan=True),
            st.booleans(), st.text(max_size=12), st.sampled_from(EDGE_STRINGS)]
    if toml:
        base.append(st.datetimes(timezones=st.none()) | st.dates() | st.times())
    return st.one_of(*base)


def _values(toml: bool):
    scal = _scalars(toml)
    return st.one_of(scal, st.lists(scal, max_size=4), st.dictionaries(st.text(max_size=6), scal, max_size=3),
                     st.lists(st.lists(st.sampled_from(SPECIAL_NUMBERS) | st.integers(-5, 5), max_size=6), max_size=6))


def _paths(doc) -> list[tuple]:
    """Every path into a document (dict keys and list indices), parents before children."""
    out = []

    def walk(node, path):
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for k, child in items:
            out.append(path + (k,))
            walk(child, path + (k,))

    walk(doc, ())
    return out


def _get(doc, path):
    for p in path:
        doc = doc[p]
    return doc


def _garble(draw, key: str) -> str:
    how = draw(st.sampled_from(["swap", "upper", "char", "empty", "dot", "space"]))
    if how == "swap":
        for a, b in UNIT_SWAPS:
            if key.endswith(a):
                return key[: -len(a)] + b
        return key + "_km"
    if how == "upper":
        return key.upper()
    if how == "char" and key:
        i = draw(st.integers(0, len(key) - 1))
        return key[:i] + draw(st.sampled_from("xyz_-.0é ")) + key[i + 1:]
    return {"empty": "", "dot": key + ".x", "space": " " + key}.get(how, key + "x")


@st.composite
def _structural(draw, doc, toml: bool):
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.sampled_from([1, 1, 1, 2, 3]))):
        paths = _paths(doc)
        if not paths:
            break
        op = draw(st.sampled_from(["delete", "duplicate", "retype", "retype", "special", "special", "special",
                                   "garble", "empty", "scalar", "move"]))
        leaves = [p for p in paths if isinstance(_get(doc, p), (int, float, str))] if op == "special" else []
        path = draw(st.sampled_from(leaves or paths))
        parent, key = _get(doc, path[:-1]), path[-1]
        if op == "delete":
            del parent[key]
        elif op == "duplicate":
            if isinstance(parent, list):
                parent.insert(key, copy.deepcopy(parent[key]))
            else:
                parent[key] = [copy.deepcopy(parent[key]), copy.deepcopy(parent[key])]
        elif op == "retype":
            parent[key] = draw(_values(toml))
        elif op == "special":
            parent[key] = draw(st.sampled_from(SPECIAL_NUMBERS))
        elif op == "garble" and isinstance(parent, dict):
            parent[_garble(draw, str(key))] = parent.pop(key)
        elif op == "empty":
            parent[key] = {} if isinstance(parent[key], dict) else []
        elif op == "scalar":
            parent[key] = draw(_scalars(toml))
        elif op == "move" and isinstance(parent, dict):
            tables = [p for p in _paths(doc) if isinstance(_get(doc, p), dict) and p != path[:-1]] or [()]
            dest = _get(doc, draw(st.sampled_from(tables)))
            dest[str(key)] = parent.pop(key)
    return doc


@st.composite
def _textual(draw, data: bytes):
    for _ in range(draw(st.integers(1, 2))):
        op = draw(st.sampled_from(["truncate", "insert", "delete_line", "duplicate_line", "swap_lines", "flip"]))
        lines = data.split(b"\n")
        if op == "truncate":
            data = data[: draw(st.integers(0, max(len(data) - 1, 0)))]
        elif op == "insert":
            i = draw(st.integers(0, len(data)))
            data = data[:i] + draw(st.binary(min_size=1, max_size=8)) + data[i:]
        elif op == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data = data[:i] + bytes([draw(st.integers(0, 255))]) + data[i + 1:]
        elif lines:
            i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            if op == "delete_line":
                del lines[i]
            elif op == "duplicate_line":
                lines.insert(i, lines[i])
            else:
                lines[i], lines[j] = lines[j], lines[i]
            data = b"\n".join(lines)
    return data


def _dump_toml(doc) -> bytes | None:
    try:
        return tomli_w.dumps(doc).encode()
    except (TypeError, ValueError):  # not representable in TOML (e.g. an array of tables holding a scalar)
        return None


def toml_inputs(bases: dict[str, str]):
    """Mutated TOML documents (bytes) from the base texts."""
    names = sorted(bases)

    @st.composite
    def build(draw):
        text = bases[draw(st.sampled_from(names))]
        if draw(st.integers(0, 3)):
            out = _dump_toml(draw(_structural(tomllib.loads(text), True)))
            if out is not None:
                return out
        return draw(_textual(text.encode()))

    return build()


def json_inputs(bases: dict[str, dict]):
    """Mutated JSON documents (bytes) from the base documents (NaN/Infinity written as Python's json does)."""
    names = sorted(bases)

    @st.composite
    def build(draw):
        doc = bases[draw(st.sampled_from(names))]
        if draw(st.integers(0, 3)):
            return json.dumps(draw(_structural(doc, False))).encode()
        return draw(_textual(json.dumps(doc, indent=1).encode()))

    return build()


# ============================================================================================ oracles

_LINE = re.compile(r"^(?P<line>\d+): (?P<rest>.*)$", re.S)


def _scenario_roots() -> set:
    from sim.io.schema import fields as schema
    return {s.name for s in schema.SECTIONS} | {"toml", "file", "years", "seed", "policy"}


def _names_a_field(text: str, roots: set) -> bool:
    """``text`` is ``<field>: <message>`` with the field ``<root>``, ``<root>.<...>`` or ``<root>[<n>]<...>``
    (keys may contain ': ', so the known roots are matched first, longest first)."""
    for root in sorted(roots, key=len, reverse=True):
        if text.startswith(root) and re.match(r"^(\.[^\n]*?|\[\d+\][^\n]*?)?: \S", text[len(root):]):
            return True
    return False


def _scenario_line_ok(line: str, src: str, roots: set) -> bool:
    """``<src>:<line>: <field>: <message>`` with the field rooted at a section (or a top-level key given); the
    line may be missing for problems found after loading (by the fleet builder, which has no text)."""
    if not line.startswith(src + ":"):
        return False
    m = _LINE.match(line[len(src) + 1:])
    rest = m["rest"] if m else line[len(src) + 1:].removeprefix(" ")
    return _names_a_field(rest, roots)


def _top_keys(data: bytes) -> set:
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        return set()
    return set(doc)


def _fail(target, why, t0, data: bytes = b"") -> Outcome:
    text = data.decode("utf-8", "replace")
    known = any(t == target and re.search(rx, why) and re.search(inp, text) for t, rx, inp, _ in KNOWN_ISSUES)
    return Outcome(target, "KNOWN" if known else "FAIL", why, time.perf_counter() - t0)


def check_scenario(data: bytes, workdir: Path) -> Outcome:
    """Load + build one scenario; see the module docstring for the oracle."""
    from sim.core.errors import KeepsimError
    from sim.jobs.assemble import build_setup
    from sim.jobs.run import load_run_scenario

    t0 = time.perf_counter()
    path = Path(workdir) / "fuzz_scenario.toml"
    path.write_bytes(data)
    src = str(path)
    try:
        with _time_limit(TIME_LIMIT_S):
            setup = build_setup(load_run_scenario(path))
    except _TimeLimit:
        return _fail("scenario", f"no answer within {TIME_LIMIT_S:g} s", t0)
    except (KeepsimError, ValueError) as exc:
        lines = str(exc).split("\n")
        roots = _scenario_roots() | _top_keys(data)
        bad = [ln for ln in lines if not _scenario_line_ok(ln, src, roots)]
        if bad:
            return _fail("scenario", f"{type(exc).__name__} line not '<file>:<line>: <field>: <message>': {bad[0]!r}",
                         t0)
        return Outcome("scenario", "rejected", str(exc), time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - this is what the fuzz looks for
        return _fail("scenario", f"unhandled {type(exc).__name__}: {exc}\n{traceback.format_exc(limit=-4)}", t0)
    garbage = _garbage(setup)
    if garbage:
        return _fail("scenario", f"accepted but {garbage}", t0)
    return Outcome("scenario", "accepted", f"{len(setup.fleet.ids)} satellites", time.perf_counter() - t0)


def _garbage(setup) -> str | None:
    f, e = setup.fleet, setup.engine
    checks = {"state_eci": f.state_eci, "mass_kg": f.mass_kg, "dry_mass_kg": f.dry_mass_kg,
              "cd_area_m2": f.cd_area_m2, "isp_s": f.isp_s}
    for name, arr in checks.items():
        if not np.all(np.isfinite(arr)):
            return f"fleet.{name} is not finite"
    if np.any(f.dry_mass_kg <= 0) or np.any(f.cd_area_m2 < 0) or np.any(f.isp_s <= 0):
        return "fleet has a non-positive dry mass or Isp, or a negative drag area"
    for name in ("duration_ns", "sample_step_ns", "check_interval_ns"):
        if not getattr(e, name) > 0:
            return f"engine.{name} = {getattr(e, name)} (must be > 0)"
    return None


def _one_line_ok(err: str, prefix: str, roots: set, syntax: re.Pattern) -> str | None:
    """None if ``err`` is one line ``<prefix><field>: <message>`` (or a located syntax error); else why not."""
    lines = err.rstrip("\n").split("\n")
    if len(lines) != 1:
        return f"{len(lines)} lines on stderr: {err[:300]!r}"
    line = lines[0]
    if not line.startswith(prefix):
        return f"does not start with {prefix!r}: {line!r}"
    rest = line[len(prefix):]
    if syntax.match(rest):
        return None
    if rest.startswith(": ") and _names_a_field(rest[2:], roots):
        return None
    return f"no '<field>: <message>' naming a field: {line!r}"


def _json_top_keys(data: bytes) -> set:
    """Top-level keys of a JSON input (an "unknown field" error names one of them)."""
    try:
        doc = json.loads(data)
    except (ValueError, RecursionError):
        return set()
    return set(map(str, doc)) if isinstance(doc, dict) else set()


def _run_cli(argv: list[str]) -> tuple[int | None, str, str | None]:
    """``(rc, stderr, escaped)``: ``escaped`` names an exception that got out of ``main``."""
    from sim.jobs.cli import main

    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), _time_limit(TIME_LIMIT_S):
            rc = main(argv)
    except _TooBig:
        return 0, "", None
    except _TimeLimit:
        return None, err.getvalue(), f"no answer within {TIME_LIMIT_S:g} s"
    except BaseException as exc:  # noqa: BLE001 - SystemExit, MemoryError, ...
        return None, err.getvalue(), f"{type(exc).__name__} escaped main: {exc}"
    return rc, err.getvalue(), None


def _cli_outcome(target: str, argv: list[str], prefix: str, roots: set, syntax: re.Pattern, t0: float,
                 data: bytes) -> Outcome:
    rc, err, escaped = _run_cli(argv)
    if escaped:
        return _fail(target, escaped, t0, data)
    if rc == 0:
        return Outcome(target, "accepted", "", time.perf_counter() - t0)
    if rc != 2:
        return _fail(target, f"exit code {rc}: {err.strip()[:400]}", t0, data)
    why = _one_line_ok(err, prefix, roots, syntax)
    if why:
        return _fail(target, why, t0, data)
    return Outcome(target, "rejected", err.strip(), time.perf_counter() - t0)


PROPAGATE_ROOTS = {"epoch_utc", "duration_s", "output_step_s", "force_model", "satellites"}
PC_ROOTS = {"r1_m", "v1_mps", "cov1_m2", "r2_m", "v2_mps", "cov2_m2", "hbr_m", "method", "cov_frame", "n_samples",
            "seed", "comment", "description", "id"}


def _stub_propagate(force, state_eci, t_s, mass_kg, cd_area_m2, **kw):
    from sim.propagation.fleet import Trajectory

    n, k = len(state_eci), len(t_s)
    if n * k > 50_000:
        raise _TooBig()
    x = np.repeat(np.asarray(state_eci, dtype=float)[:, None, :], k, axis=1)
    return Trajectory(np.asarray(t_s), x, np.repeat(np.asarray(mass_kg)[:, None], k, axis=1), None,
                      np.zeros(n, dtype=int))


def check_propagate(data: bytes, workdir: Path, real_propagation: bool = False) -> Outcome:
    """``keepsim propagate`` on one input (propagation stubbed unless ``real_propagation``)."""
    t0 = time.perf_counter()
    src = Path(workdir) / "in.json"
    src.write_bytes(data)
    argv = ["propagate", str(src), "--out", str(Path(workdir) / "out.csv")]
    roots = PROPAGATE_ROOTS | _json_top_keys(data)
    syntax = re.compile(r"^(:\d+: invalid JSON: \S|: expected a JSON object at the top level$)")
    if real_propagation:
        return _cli_outcome("propagate", argv, "keepsim propagate: in.json", roots, syntax, t0, data)
    with mock.patch("sim.jobs.propagate.propagate_states", _stub_propagate):
        return _cli_outcome("propagate", argv, "keepsim propagate: in.json", roots, syntax, t0, data)


def check_pc(data: bytes, workdir: Path) -> Outcome:
    """``keepsim pc`` on one case file."""
    t0 = time.perf_counter()
    src = Path(workdir) / "case.json"
    src.write_bytes(data)
    syntax = re.compile(r"^(: not valid JSON \(.* at line \d+ column \d+\)|: expected a JSON object with fields .*)$")
    return _cli_outcome("pc", ["pc", str(src)], f"keepsim pc: {src}", PC_ROOTS | _json_top_keys(data), syntax, t0,
                        data)


def check_revisit(data: bytes, workdir: Path) -> Outcome:
    """``keepsim revisit`` on one case, the job replaced by its case reader."""
    import sim.jobs.revisit as rv

    t0 = time.perf_counter()
    src = Path(workdir) / "case.toml"
    src.write_bytes(data)

    def only_load(case_path, out_dir, **_options):  # progress=... and any later option
        rv.load_case(case_path)
        return {"cases": []}

    roots = {"satellite", "target", "model", "planner"} | _top_keys(data)
    with mock.patch.object(rv, "run_revisit", only_load):
        rc, err, escaped = _run_cli(["revisit", str(src), "--out", str(Path(workdir) / "out")])
    if escaped:
        return _fail("revisit", escaped, t0)
    if rc == 0:
        return Outcome("revisit", "accepted", "", time.perf_counter() - t0)
    if rc != 2:
        return _fail("revisit", f"exit code {rc}: {err.strip()[:400]}", t0)
    lines = err.rstrip("\n").split("\n")
    lines[0] = lines[0].removeprefix("keepsim revisit: ")
    syntax = re.compile(r"^case\.toml:\d+: TOML syntax: \S")
    bad = [ln for ln in lines if not (syntax.match(ln) or _scenario_line_ok(ln, "case.toml", roots))]
    if bad:
        return _fail("revisit", f"line not 'case.toml:<line>: <field>: <message>': {bad[0]!r}", t0)
    return Outcome("revisit", "rejected", "\n".join(lines), time.perf_counter() - t0)


CHECKS = {"scenario": check_scenario, "propagate": check_propagate, "pc": check_pc, "revisit": check_revisit}


def strategies(workdir: Path) -> dict:
    """The input strategy of every target (scenario support files are written to ``workdir``)."""
    return {"scenario": toml_inputs(scenario_bases(Path(workdir))), "propagate": json_inputs(propagate_bases()),
            "pc": json_inputs(pc_bases()), "revisit": toml_inputs(revisit_bases())}


def base_inputs(workdir: Path) -> dict[str, dict[str, bytes]]:
    """The unmutated bases of every target, ``{target: {name: bytes}}``."""
    return {"scenario": {k: t.encode() for k, t in scenario_bases(Path(workdir)).items()},
            "propagate": {k: json.dumps(d).encode() for k, d in propagate_bases().items()},
            "pc": {k: json.dumps(d).encode() for k, d in pc_bases().items()},
            "revisit": {k: t.encode() for k, t in revisit_bases().items()}}


# ============================================================================================ lifecycle targets
# Three more targets for the classes of issue 17: output paths checked before the work (``outpath``), deeply
# nested documents (``nested``) and runs killed at a named step, finalisation included (``finalize``). Their
# inputs are small JSON case descriptions (bytes, like the others, so failures can be saved and replayed).

LIFECYCLE_TARGETS = ("outpath", "nested", "finalize")

#: Output options: (command, option, kind of path it takes).
OUTPUT_OPTIONS = (("run", "--out", "dir"), ("run", "--rrd", "file"), ("screen", "--out", "dir"),
                  ("replay", "--rrd", "file"), ("compare", "--out", "dir"), ("propagate", "--out", "file"))
#: What the path given is, before the command runs.
PATH_KINDS = ("new", "new_deep", "empty_dir", "file", "under_file", "fifo", "symlink_to_file", "symlink_to_dir",
              "foreign_dir", "empty")


def _tiny_run(days: float, policy: str) -> str:
    """The small scenario (:func:`tests.scenarios.small_scenario`) for ``days`` under ``policy`` at its defaults."""
    return small_scenario(name="tiny", duration_days=days, policy=policy, max_decay_km=None)


class _WorkStarted(BaseException):
    """Raised where a command's real work begins (not an ``Exception``: passes ``main``)."""


class _Killed(BaseException):
    """The fault hook's in-process stand-in for ``os._exit``."""


def _work_started(*args, **kwargs):
    raise _WorkStarted()


def _path_is_good(kind: str, takes: str, command: str) -> bool:
    if takes == "dir":
        return kind in ("new", "new_deep", "empty_dir", "symlink_to_dir") or (kind == "foreign_dir"
                                                                             and command != "run")
    return kind in ("new", "new_deep", "file")


def _make_path(base: Path, kind: str) -> tuple[str, callable]:
    """The path of ``kind`` under ``base`` and a function telling whether what was there is unchanged."""
    base.mkdir(parents=True, exist_ok=True)
    (base / "target.txt").write_text("precious")
    (base / "target_dir").mkdir(exist_ok=True)
    p = base / "out"
    same = {"file": lambda: p.read_text() == "precious", "fifo": lambda: p.is_fifo(),
            "symlink_to_file": lambda: p.is_symlink() and (base / "target.txt").read_text() == "precious",
            "symlink_to_dir": lambda: p.is_symlink(),
            "foreign_dir": lambda: (p / "thesis.txt").read_text() == "mine"}.get(kind, lambda: True)
    if kind == "new_deep":
        p = base / "a" / "b" / "out"
    elif kind == "empty_dir":
        p.mkdir()
    elif kind == "file":
        p.write_text("precious")
    elif kind == "under_file":
        p = base / "target.txt" / "out"
    elif kind == "fifo":
        os.mkfifo(p)
    elif kind == "symlink_to_file":
        p.symlink_to(base / "target.txt")
    elif kind == "symlink_to_dir":
        p.symlink_to(base / "target_dir")
    elif kind == "foreign_dir":
        p.mkdir()
        (p / "thesis.txt").write_text("mine")
    elif kind == "empty":
        return "", same
    return str(p), same


def outpath_inputs():
    return st.builds(lambda opt, kind: json.dumps({"command": opt[0], "option": opt[1], "kind": kind}).encode(),
                     st.sampled_from(OUTPUT_OPTIONS), st.sampled_from(PATH_KINDS))


def _outpath_argv(case: dict, path: str, work: Path) -> list[str]:
    scn = work / "tiny.toml"
    if not scn.exists():
        scn.write_text(_tiny_run(0.1, "none"))
    cmd, opt = case["command"], case["option"]
    if cmd == "run":
        return ["run", str(scn), "--out", path] if opt == "--out" else \
            ["run", str(scn), "--out", str(work / "fresh" / str(time.monotonic_ns())), "--rrd", path]
    if cmd == "screen":
        return ["screen", str(scn), "--days", "0.1", "--out", path]
    if cmd == "compare":
        return ["compare", str(scn), "--policies", "none", "--workers", "1", "--out", path]
    if cmd == "replay":
        run_dir = work / "replay_src"
        if not run_dir.exists():
            run_dir.mkdir()
            shutil.copy(scn, run_dir / "scenario.toml")
            (run_dir / "samples.parquet").write_bytes(b"")
        return ["replay", str(run_dir), "--rrd", path]
    src = work / "prop_in.json"
    src.write_text(json.dumps(propagate_bases()["drag.json"]))
    return ["propagate", str(src), "--out", path]


def check_outpath(data: bytes, workdir: Path) -> Outcome:
    """An output option given a path of some kind: a good path reaches the work; a bad one is refused before
    the work starts, exit 2, one line naming the option or the path, and what was there is left unchanged."""
    t0 = time.perf_counter()
    case = json.loads(data)
    base = Path(workdir) / f"case_{time.monotonic_ns()}"
    path, unchanged = _make_path(base, case["kind"])
    argv = _outpath_argv(case, path, Path(workdir))
    patches = [mock.patch("sim.jobs.run.make_simulation", _work_started),
               mock.patch("sim.jobs.screen.screen_scenario", _work_started),
               mock.patch("sim.jobs.compare._run_one", _work_started),
               mock.patch("sim.jobs.run.read_table", _work_started),
               mock.patch("sim.jobs.propagate.propagate_states", _work_started)]
    out, err = io.StringIO(), io.StringIO()
    started, rc = False, None
    with contextlib.ExitStack() as stack:
        for p in patches:
            stack.enter_context(p)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), _time_limit(TIME_LIMIT_S):
                rc = main_cli(argv)
        except _WorkStarted:
            started = True
        except BaseException as exc:  # noqa: BLE001 - what the fuzz looks for
            return _fail("outpath", f"{type(exc).__name__} escaped main: {exc}", t0, data)
    good = _path_is_good(case["kind"], dict((o[1], o[2]) for o in OUTPUT_OPTIONS if o[0] == case["command"])
                         [case["option"]], case["command"])
    label = f"{case['command']} {case['option']} <{case['kind']}>"
    if good:
        if not started:
            return _fail("outpath", f"{label}: a good path was refused: exit {rc}: {err.getvalue().strip()[:300]}",
                         t0, data)
        return Outcome("outpath", "accepted", label, time.perf_counter() - t0)
    if started:
        return _fail("outpath", f"{label}: the work started before the bad path was refused", t0, data)
    lines = err.getvalue().rstrip("\n").split("\n")
    if rc != 2 or len(lines) != 1 or "internal error" in lines[0] or not (case["option"] in lines[0]
                                                                         or (path and path in lines[0])):
        return _fail("outpath", f"{label}: exit {rc}, stderr {err.getvalue().strip()[:300]!r}", t0, data)
    if not unchanged():
        return _fail("outpath", f"{label}: what was at the path changed", t0, data)
    return Outcome("outpath", "rejected", lines[0], time.perf_counter() - t0)


def main_cli(argv):
    from sim.jobs.cli import main

    return main(argv)


NESTING_DEPTHS = (1, 2, 10, 99, 100, 101, 300, 1000, 5000, 30_000)


def nested_inputs(workdir: Path):
    """A base input of one of the four readers with one value replaced by arrays/tables nested ``depth`` deep."""
    bases = {"scenario": scenario_bases(Path(workdir)), "revisit": revisit_bases()}

    @st.composite
    def build(draw):
        target = draw(st.sampled_from(TARGETS))
        depth = draw(st.sampled_from(NESTING_DEPTHS) | st.integers(1, 3000))
        brace = draw(st.booleans())
        if target in ("propagate", "pc"):
            doc = copy.deepcopy((propagate_bases() if target == "propagate" else pc_bases())[
                draw(st.sampled_from(["drag.json", "nodrag.json"] if target == "propagate"
                                     else ["foster.json", "chan.json"]))])
            key = draw(st.sampled_from(sorted(doc)))
            doc[key] = "@@NEST@@"
            nest = ('{"a": ' * depth + "1" + "}" * depth) if brace else ("[" * depth + "]" * depth)
            text = json.dumps(doc).replace('"@@NEST@@"', nest)
        else:
            names = sorted(bases[target])
            text = bases[target][draw(st.sampled_from(names))]
            nest = ("{a = " * depth + "1" + "}" * depth) if brace else ("[" * depth + "1" + "]" * depth)
            lines = text.split("\n")
            at = draw(st.integers(0, len(lines)))
            lines.insert(at, f"nested_value = {nest}")
            text = "\n".join(lines)
        return json.dumps({"target": target}).encode() + b"\n" + text.encode()

    return build()


def check_nested(data: bytes, workdir: Path) -> Outcome:
    """The reader's own oracle (:data:`CHECKS`) on a deeply nested document: never an exception, never exit 1."""
    head, _, body = data.partition(b"\n")
    target = json.loads(head)["target"]
    out = CHECKS[target](body, workdir)
    return dataclasses.replace(out, target="nested", detail=f"[{target}] {out.detail}")


#: Kill points of the ``finalize`` target: (step, n) with the checkpoints of a 0.25-day run (24 samples each).
KILL_STEPS = (("flush", 1), ("flush", 2), ("checkpoint", 1), ("checkpoint", 3), ("checkpoint", 4),
              *(("finalize", k) for k in range(1, 10)))


def finalize_inputs():
    kill = st.sampled_from([f"{s}:{n}" for s, n in KILL_STEPS]) | st.builds(
        lambda s, n, how: f"{s}:{n}{how}", st.sampled_from(["flush", "checkpoint", "finalize"]), st.integers(1, 12),
        st.sampled_from(["", "", ":term"]))
    return st.builds(lambda first, second, rrd, policy: json.dumps(
        {"kill": first, "kill_on_resume": second, "rrd": rrd, "policy": policy}).encode(),
        kill, st.none() | kill, st.booleans(), st.sampled_from(["deadband", "none"]))


_REFERENCES: dict = {}


def _finalize_reference(workdir: Path, policy: str, rrd: bool) -> Path:
    key = (str(workdir), policy, rrd)
    if key not in _REFERENCES:
        base = Path(workdir) / f"reference_{policy}_{int(rrd)}"
        shutil.rmtree(base, ignore_errors=True)
        base.mkdir(parents=True)
        (base / "scn.toml").write_text(_tiny_run(0.25, policy))
        argv = ["run", str(base / "scn.toml"), "--out", str(base / "run")] + (
            ["--rrd", str(base / "run.rrd")] if rrd else [])
        with contextlib.redirect_stdout(io.StringIO()):
            assert main_cli(argv) == 0
        _REFERENCES[key] = base / "run"
    return _REFERENCES[key]


def check_finalize(data: bytes, workdir: Path) -> Outcome:
    """Kill a tiny run at a named step (and maybe its resume at another), then resume: exit 0 with the tables of
    an uninterrupted run, or exit 2 with one clear line; never exit 0 with rows missing or different."""
    import pandas as pd

    import sim.jobs.rundir

    t0 = time.perf_counter()
    case = json.loads(data)
    ref = _finalize_reference(Path(workdir), case["policy"], case["rrd"])
    base = Path(workdir) / f"trial_{time.monotonic_ns()}"
    base.mkdir()
    (base / "scn.toml").write_text(_tiny_run(0.25, case["policy"]))
    out = base / "run"
    rrd = ["--rrd", str(base / "run.rrd")] if case["rrd"] else []
    steps = [(["run", str(base / "scn.toml"), "--out", str(out), *rrd], case["kill"])]
    if case["kill_on_resume"]:
        steps.append((["run", "--resume", str(out)], case["kill_on_resume"]))
    steps.append((["run", "--resume", str(out)], None))
    err = io.StringIO()
    rc = None

    def killed(step, n):
        raise _Killed()

    with mock.patch.object(sim.jobs.rundir, "hard_exit", killed):
        for argv, fault in steps:
            if fault:
                os.environ["KEEPSIM_FAULT_AT"] = fault
            try:
                with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err), \
                        _time_limit(TIME_LIMIT_S):
                    rc = main_cli(argv)
            except _Killed:
                rc = None
            except BaseException as exc:  # noqa: BLE001
                return _fail("finalize", f"{case}: {type(exc).__name__} escaped main: {exc}", t0, data)
            finally:
                os.environ.pop("KEEPSIM_FAULT_AT", None)
            if rc not in (None, 0, 2, 143):
                return _fail("finalize", f"{case}: exit {rc}: {err.getvalue().strip()[-300:]}", t0, data)
    if rc == 2:
        last = err.getvalue().rstrip("\n").split("\n")[-1]
        if "internal error" in last:
            return _fail("finalize", f"{case}: {last}", t0, data)
        return Outcome("finalize", "rejected", last, time.perf_counter() - t0)
    if rc != 0:
        return _fail("finalize", f"{case}: the last resume gave exit {rc}", t0, data)
    for name in ("samples", "manoeuvres", "events"):
        try:
            got = pd.read_parquet(out / f"{name}.parquet")
        except (OSError, ValueError) as exc:
            return _fail("finalize", f"{case}: exit 0 but {name}.parquet unreadable: {exc}", t0, data)
        want = pd.read_parquet(ref / f"{name}.parquet")
        if not got.equals(want):
            return _fail("finalize", f"{case}: exit 0 but {name} has {len(got)} rows, not the {len(want)} of an "
                                     "uninterrupted run (or differs)", t0, data)
    left = {p.name for p in out.iterdir()} & {"checkpoint.npz", "finalize.json", "parts"}
    if left or not (out / "summary.json").exists() or (case["rrd"] and not (base / "run.rrd").exists()):
        return _fail("finalize", f"{case}: exit 0 but the directory is not finished ({sorted(left)})", t0, data)
    shutil.rmtree(base, ignore_errors=True)
    return Outcome("finalize", "accepted", str(case), time.perf_counter() - t0)


CHECKS.update({"outpath": check_outpath, "nested": check_nested, "finalize": check_finalize})


def lifecycle_strategies(workdir: Path) -> dict:
    """The input strategies of :data:`LIFECYCLE_TARGETS`."""
    return {"outpath": outpath_inputs(), "nested": nested_inputs(Path(workdir)), "finalize": finalize_inputs()}
