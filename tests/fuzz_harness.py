"""Fuzzing keepsim's input readers: mutated scenario TOML, ``propagate`` JSON, ``pc`` case JSON, ``revisit`` TOML.

Four targets of mutated inputs, each a ``check_<target>(data: bytes, workdir) -> Outcome`` and a hypothesis strategy of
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

Two more (:data:`INPUT_CLASS_TARGETS`, :func:`input_class_strategies`) cover what users get wrong and what they ask
too much of. ``units`` changes ONE physical value of a base input of the four readers the way units go wrong (km for
m and back, km^3/s^2 for mu, deg/s for rad/s, deg for rad and back, cm^2 for m^2, g/cm^3 and x1e3 densities, km/s
for m/s, grams, mN, percent; a number written as a string; :data:`UNIT_MISTAKES`). Its oracle: the reader's own
(above), and a rejection must have a line naming the field changed (``<...>.<key>: ...``, its twin in another unit,
or ``<key> = <value>`` quoted by a check across fields); an acceptance is FAIL unless the value is inside
:data:`sim.core.plausible.PLAUSIBLE` for its quantity (:data:`PLAUSIBLE_KEYS`; a density: within the table's band at
its base altitude) and the input is physically sane: every orbit bound, its perigee at least :data:`MIN_PERIGEE_M`
above Re (150 km for a scenario's built fleet, 100 km for ``propagate`` and ``pc`` states and the revisit case's
``a - Re``) and its position below :data:`sim.core.plausible.MAX_ALTITUDE_M`; an accepted string is FAIL.

``sizes`` asks for huge work (run spans and ``--years``, ``sample_step_s = 1`` over 100 years, many shells of
100,000 satellites, a duplicate id against a large shell, ``propagate`` durations, output steps and satellite
counts, revisit thrust, mu and Re, ``screen --days``) through the real CLI in a child process (:func:`run_watched`:
its own session, ``RLIMIT_AS`` and ``RLIMIT_FSIZE``, its CPU time and resident set polled). Its oracle: within
:data:`SIZE_TIME_LIMIT_S` of CPU time and a growth of the peak resident set of at most :data:`SIZE_MEMORY_GROWTH_B`,
exit 2 with one line ``keepsim <cmd>: ...`` naming the knob (:data:`KNOB_NAMES`), or exit 0 (for ``run``: its first
checkpoint reached, ``KEEPSIM_FAULT_AT=flush:1``, the work started) only for a request within what keepsim states it
does (:func:`must_refuse`); a kill by the watchdog or a signal, exit 1, or an accepted huge request is FAIL.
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
    return _scenario_result(data, workdir)[0]


def _scenario_result(data: bytes, workdir: Path) -> tuple[Outcome, object]:
    """The outcome of :func:`check_scenario` and the built setup (``None`` unless accepted)."""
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
        return _fail("scenario", f"no answer within {TIME_LIMIT_S:g} s", t0), None
    except (KeepsimError, ValueError) as exc:
        lines = str(exc).split("\n")
        roots = _scenario_roots() | _top_keys(data)
        bad = [ln for ln in lines if not _scenario_line_ok(ln, src, roots)]
        if bad:
            return _fail("scenario", f"{type(exc).__name__} line not '<file>:<line>: <field>: <message>': {bad[0]!r}",
                         t0), None
        return Outcome("scenario", "rejected", str(exc), time.perf_counter() - t0), None
    except Exception as exc:  # noqa: BLE001 - this is what the fuzz looks for
        trace = traceback.format_exc(limit=-4)
        return _fail("scenario", f"unhandled {type(exc).__name__}: {exc}\n{trace}", t0), None
    garbage = _garbage(setup)
    if garbage:
        return _fail("scenario", f"accepted but {garbage}", t0), None
    return Outcome("scenario", "accepted", f"{len(setup.fleet.ids)} satellites", time.perf_counter() - t0), setup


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


# ============================================================================================ unit mistakes
# The ``units`` target: one physical value of a base input of a reader changed the way users get units wrong.
# Its inputs are a JSON header line (reader, path of the value, mistake) and the reader's document.

UNIT_READERS = ("scenario", "propagate", "revisit", "pc")
#: The mistake that writes a number (or each element of a vector) as a string.
AS_STRING = "a number written as a string"
#: Unit mistakes: ``name: (how a key ends, factor applied to the value)``; a factor applies to a number or to every
#: element of a vector of numbers.
UNIT_MISTAKES = {
    "metres under a _km key": ("_km", 1e3),
    "km under a _m key": ("_m", 1e-3),
    "cm^2 under a _m2 key": ("_m2", 1e4),
    "km^3/s^2 for m^3/s^2": ("_m3ps2", 1e-9),
    "deg/s for rad/s": ("_radps", 180.0 / math.pi),
    "radians under a _deg key": ("_deg", math.pi / 180.0),
    "degrees under a _rad key": ("_rad", 180.0 / math.pi),
    "g/cm^3 for kg/m^3": ("_kgpm3", 1e-3),
    "a density 1000 times too large": ("_kgpm3", 1e3),
    "km/s for m/s": ("_mps", 1e-3),
    "grams for kg": ("_kg", 1e3),
    "mN for N": ("_n", 1e3),
    "percent for a fraction": ("_frac", 100.0),
}
#: The quantity of :data:`sim.core.plausible.PLAUSIBLE` a key holds, and the factor of its unit to SI.
PLAUSIBLE_KEYS = {
    "mu_m3ps2": ("mu_m3ps2", 1.0), "re_m": ("re_m", 1.0), "earth_rotation_radps": ("earth_rotation_radps", 1.0),
    "j2_value": ("j2", 1.0), "j2": ("j2", 1.0), **{f"j{n}": ("zonal", 1.0) for n in range(3, 7)},
    "altitude_km": ("altitude_m", 1e3), "altitude_m": ("altitude_m", 1.0), "drag_area_m2": ("area_m2", 1.0),
    "srp_area_m2": ("area_m2", 1.0), "mass_kg": ("mass_kg", 1.0), "thrust_n": ("thrust_n", 1.0),
    "isp_s": ("isp_s", 1.0), "h0_km": ("atmosphere_h0_m", 1e3), "h0_m": ("atmosphere_h0_m", 1.0),
    "scale_height_km": ("scale_height_m", 1e3), "scale_height_m": ("scale_height_m", 1.0),
}
#: The lowest perigee altitude of an accepted input, m: 100 km for ``propagate``, ``pc`` and the revisit case's
#: ``a - Re`` (their readers' limits), 150 km for a scenario's satellites (:data:`sim.core.plausible.MIN_ALTITUDE_M`).
MIN_PERIGEE_M = {"scenario": 150e3, "propagate": 100e3, "revisit": 100e3, "pc": 100e3}


def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _is_physical(x) -> bool:
    """A number or a non-empty vector of numbers (what a unit mistake can change)."""
    return _is_number(x) or (isinstance(x, list) and bool(x) and all(_is_number(e) for e in x))


def _nonzero(x) -> bool:
    return any(e != 0 for e in x) if isinstance(x, list) else x != 0


def unit_mistakes_of(doc) -> list[tuple[tuple, str]]:
    """Every ``(path, mistake)`` that applies to a document: a physical value under a key and a mistake of its unit
    (the string mistake applies to every number)."""
    out = []
    for path in _paths(doc):
        value = _get(doc, path)
        if not isinstance(path[-1], str) or not _is_physical(value):
            continue
        out += [(path, name) for name, (suffix, _) in UNIT_MISTAKES.items()
                if path[-1].endswith(suffix) and _nonzero(value)]
        out.append((path, AS_STRING))
    return out


def with_unit_mistake(doc, path: tuple, mistake: str):
    """A copy of ``doc`` with the value at ``path`` changed by ``mistake``."""
    doc = copy.deepcopy(doc)
    parent, value = _get(doc, path[:-1]), _get(doc, path)
    if mistake == AS_STRING:
        change = repr
    else:
        factor = UNIT_MISTAKES[mistake][1]

        def change(x):
            return x * factor
    parent[path[-1]] = [change(e) for e in value] if isinstance(value, list) else change(value)
    return doc


def unit_bases(workdir: Path) -> dict[str, dict[str, dict]]:
    """The decoded base documents of every reader, ``{reader: {name: document}}``; only bases accepted as they
    are (the ``everything`` scenario is there in its runnable variant)."""
    scenarios = {k: tomllib.loads(t) for k, t in scenario_bases(Path(workdir)).items()
                 if k != "sso_msis_everything.toml"}
    scenarios["walker_constants.toml"] = _with_constants(scenarios["walker.toml"])
    return {"scenario": scenarios, "propagate": propagate_bases(),
            "revisit": {k: tomllib.loads(t) for k, t in revisit_bases().items()}, "pc": pc_bases()}


def _with_constants(doc: dict) -> dict:
    """A scenario with the Earth constants and the optional spacecraft keys written out (at their defaults), so that
    they too get unit mistakes (no bundled scenario gives them)."""
    from sim.core.constants import EARTH_J2, EARTH_MU_M3PS2, EARTH_RE_M, EARTH_ROTATION_RADPS

    doc = copy.deepcopy(doc)
    doc["force_model"].update(mu_m3ps2=EARTH_MU_M3PS2, re_m=EARTH_RE_M, earth_rotation_radps=EARTH_ROTATION_RADPS,
                              j2_value=EARTH_J2)
    doc["spacecraft"].update(thrust_n=0.1, srp_area_m2=doc["spacecraft"]["drag_area_m2"])
    return doc


def _encode(reader: str, doc) -> bytes:
    return tomli_w.dumps(doc).encode() if reader in ("scenario", "revisit") else json.dumps(doc).encode()


def unit_input(reader: str, doc, path: tuple, mistake: str) -> bytes:
    """One ``units`` input: the header line and the document with the mistake."""
    head = json.dumps({"target": reader, "path": list(path), "mistake": mistake})
    return head.encode() + b"\n" + _encode(reader, with_unit_mistake(doc, path, mistake))


def every_unit_input(workdir: Path) -> list[bytes]:
    """Every ``units`` input: each mistake that applies to each value of each base of each reader (a thousand)."""
    bases = unit_bases(Path(workdir))
    return [unit_input(r, bases[r][name], path, mistake) for r in UNIT_READERS for name in sorted(bases[r])
            for path, mistake in unit_mistakes_of(bases[r][name])]


def units_inputs(workdir: Path, readers: tuple = UNIT_READERS):
    """A reader, one of its bases and one unit mistake of one of its values (each reader equally often)."""
    bases = unit_bases(Path(workdir))
    cases = {r: [(name, path, mistake) for name in sorted(bases[r])
                 for path, mistake in unit_mistakes_of(bases[r][name])] for r in readers}

    @st.composite
    def build(draw):
        reader = draw(st.sampled_from(readers))
        name, path, mistake = draw(st.sampled_from(cases[reader]))
        return unit_input(reader, bases[reader][name], path, mistake)

    return build()


def _stem(key: str) -> str:
    """A key without its unit suffix (``altitude_km`` -> ``altitude``): a message may name either twin."""
    for suffix in sorted({s for s, _ in UNIT_MISTAKES.values()} | {"_s", "_utc"}, key=len, reverse=True):
        if key.endswith(suffix):
            return key[: -len(suffix)]
    return key


def _names_key(message: str, key: str) -> bool:
    """Some line of ``message`` names the field ``key`` (or its twin in another unit) as ``<...>.key: ...``, or
    quotes its value as ``key = ...`` (a check across fields that blames the other one)."""
    stem = re.escape(_stem(key))
    field = re.compile(rf"(^|[\s.\]]){stem}(_[a-z0-9]+)*(\[\d+\])?: ")
    quoted = re.compile(rf"(^|[\s(]){stem}(_[a-z0-9]+)* = ")
    return any(field.search(line) or quoted.search(line) for line in message.split("\n"))


def _apsides_altitude_m(state, mu_m3ps2: float, re_m: float) -> tuple[float, float, float]:
    """Specific orbital energy (J/kg), perigee altitude and position altitude (m) of a ``(6,)`` state; the perigee
    radius is ``p / (1 + e)`` (0 for zero angular momentum: the orbit falls through the centre)."""
    r, v = np.asarray(state[:3], dtype=float), np.asarray(state[3:], dtype=float)
    rn = float(np.linalg.norm(r))
    h2 = float(np.dot(np.cross(r, v), np.cross(r, v)))
    energy = float(np.dot(v, v)) / 2 - mu_m3ps2 / rn
    e = math.sqrt(max(0.0, 1 + 2 * energy * h2 / mu_m3ps2**2))
    return energy, h2 / mu_m3ps2 / (1 + e) - re_m, rn - re_m


def _orbits_problem(states, ids, mu_m3ps2: float, re_m: float, min_perigee_m: float) -> str | None:
    """Why orbits are not physically sane (a perigee below ``min_perigee_m``, unbound, or a position beyond
    :data:`sim.core.plausible.MAX_ALTITUDE_M`), or ``None``."""
    from sim.core.plausible import MAX_ALTITUDE_M

    for sid, state in zip(ids, states, strict=True):
        energy, perigee_m, altitude_m = _apsides_altitude_m(state, mu_m3ps2, re_m)
        if energy >= 0:
            return f"satellite {sid} is on an unbound orbit"
        if perigee_m < min_perigee_m:
            return (f"satellite {sid} has its perigee {perigee_m / 1e3:.6g} km above Re (below "
                    f"{min_perigee_m / 1e3:g} km)")
        if altitude_m > MAX_ALTITUDE_M:
            return f"satellite {sid} is {altitude_m / 1e3:.6g} km above Re (above {MAX_ALTITUDE_M / 1e3:g} km)"
    return None


def _scenario_sanity(doc, setup) -> str | None:
    earth = setup.force.earth
    return _orbits_problem(setup.fleet.state_eci, setup.fleet.ids, earth.mu_m3ps2, earth.re_m,
                           MIN_PERIGEE_M["scenario"])


def _propagate_sanity(doc, setup) -> str | None:
    from sim.core.constants import EARTH_MU_M3PS2, EARTH_RE_M

    fm = doc.get("force_model", {})
    sats = doc["satellites"]
    states = [list(s["r_eci_m"]) + list(s["v_eci_mps"]) for s in sats]
    return _orbits_problem(states, [s["id"] for s in sats], fm.get("mu_m3ps2", EARTH_MU_M3PS2),
                           fm.get("re_m", EARTH_RE_M), MIN_PERIGEE_M["propagate"])


def _revisit_sanity(doc, setup) -> str | None:
    from sim.core.constants import EARTH_RE_M
    from sim.core.plausible import MAX_ALTITUDE_M

    altitude_m = doc["satellite"]["a_km"] * 1e3 - doc.get("model", {}).get("re_m", EARTH_RE_M)
    if not MIN_PERIGEE_M["revisit"] <= altitude_m <= MAX_ALTITUDE_M:
        return (f"a - Re = {altitude_m / 1e3:.6g} km (outside [{MIN_PERIGEE_M['revisit'] / 1e3:g}, "
                f"{MAX_ALTITUDE_M / 1e3:g}] km)")
    return None


def _pc_sanity(doc, setup) -> str | None:
    from sim.core.constants import EARTH_MU_M3PS2, EARTH_RE_M

    states = [doc["r1_m"] + doc["v1_mps"], doc["r2_m"] + doc["v2_mps"]]
    return _orbits_problem(states, ["1", "2"], EARTH_MU_M3PS2, EARTH_RE_M, MIN_PERIGEE_M["pc"])


SANITY = {"scenario": _scenario_sanity, "propagate": _propagate_sanity, "revisit": _revisit_sanity,
          "pc": _pc_sanity}


def _implausible_value(doc, path: tuple) -> str | None:
    """Why the value at ``path`` is outside :data:`sim.core.plausible.PLAUSIBLE` for its quantity (an exponential
    atmosphere's density: outside the table's band at its base altitude), or ``None``."""
    from sim.core.plausible import implausible
    from sim.forces.atmosphere.exponential import implausible_density

    key, value, parent = path[-1], _get(doc, path), _get(doc, path[:-1])
    if key in PLAUSIBLE_KEYS and _is_number(value):
        quantity, to_si = PLAUSIBLE_KEYS[key]
        return implausible(quantity, value * to_si)
    if key == "rho0_kgpm3" and _is_number(value):
        h0_m = parent["h0_m"] if "h0_m" in parent else parent.get("h0_km", 0.0) * 1e3
        return implausible_density(value, h0_m)
    return None


def check_units(data: bytes, workdir: Path) -> Outcome:
    """One unit mistake: rejected by the reader's oracle with a line naming the field changed, or accepted only
    with the value inside :data:`sim.core.plausible.PLAUSIBLE` for its quantity and physically sane orbits
    (:data:`MIN_PERIGEE_M`); an accepted number written as a string is FAIL."""
    t0 = time.perf_counter()
    head, _, body = data.partition(b"\n")
    case = json.loads(head)
    reader, path, mistake = case["target"], tuple(case["path"]), case["mistake"]
    label = f"[{reader}] {'.'.join(map(str, path))} ({mistake})"
    out, setup = _scenario_result(body, workdir) if reader == "scenario" else (CHECKS[reader](body, workdir), None)
    if out.status == "rejected":
        if not _names_key(out.detail, path[-1]):
            return _fail("units", f"{label}: rejected, but no line names {path[-1]}: {out.detail[:300]!r}", t0, data)
        return Outcome("units", "rejected", f"{label}: {out.detail.split(chr(10))[0]}", time.perf_counter() - t0)
    if out.status != "accepted":
        return dataclasses.replace(out, target="units", detail=f"{label}: {out.detail}")
    doc = tomllib.loads(body.decode()) if reader in ("scenario", "revisit") else json.loads(body)
    why = ("the string was taken as a number" if mistake == AS_STRING else
           _implausible_value(doc, path) or SANITY[reader](doc, setup))
    if why:
        return _fail("units", f"{label}: accepted, but {why}", t0, data)
    return Outcome("units", "accepted", label, time.perf_counter() - t0)


# ============================================================================================ sizes
# The ``sizes`` target: inputs asking for huge work (run spans, sample steps, fleets, a duplicate id against a large
# shell, propagate durations and output counts, revisit thrust and mu, screening horizons), each run through the
# real CLI in a child process under a time and a memory watchdog. Its inputs are a JSON case: the command and the
# knobs changed from a small base.

SIZE_COMMANDS = ("run", "propagate", "revisit", "screen")
#: Limit of one case, s of the child's CPU time (user + system: what a hang burns, whatever the machine's load),
#: and of its wall-clock time (a child blocked without computing), s.
SIZE_TIME_LIMIT_S = 20.0
SIZE_WALL_LIMIT_S = 60.0
#: Largest growth of the child's peak resident set over a small run's, bytes.
SIZE_MEMORY_GROWTH_B = int(1.5 * 2**30)
#: Peak resident set of a small run, bytes: 250 MB measured for ``keepsim run`` of the 2-satellite scenario of
#: :func:`tests.scenarios.small_scenario` (``os.wait4``'s ``ru_maxrss``), rounded up.
SMALL_RUN_RSS_B = 512 * 2**20
#: Address space of the child (``RLIMIT_AS``): a hard stop that keeps a runaway allocation off the machine (a small
#: run's address space is below 1.5 GiB; an allocation beyond it is a ``MemoryError``, exit 1: FAIL).
SIZE_ADDRESS_SPACE_B = 4 * 2**30
#: Largest file the child may write (``RLIMIT_FSIZE``; beyond, the kernel ends it with SIGXFSZ: FAIL).
SIZE_FILE_B = 2**30
#: What keepsim states it does at most; a request beyond must be refused: a run span and a propagate duration of
#: 100 Julian years, a fleet of 100,000 satellites, a screening horizon of 3652.5 days, and table rows (satellites x
#: output times) of 1e10, far above any bound a reader states (no legitimate input comes near).
MAX_SPAN_DAYS = 36525.0
MAX_FLEET = 100_000
MAX_SCREEN_DAYS = 3652.5
HUGE_ROWS = 1e10
#: The names a refusal of each knob may give (one of them must be on the line).
KNOB_NAMES = {"duration_days": ("duration_days",), "years": ("years",), "sample_step_s": ("sample_step_s",),
              "shells": ("shells", "satellites", "fleet"), "duplicate": ("id",), "duration_s": ("duration_s",),
              "output_step_s": ("output_step_s", "duration_s"), "satellites": ("satellites",),
              "thrust_n": ("thrust_n",), "mass_kg": ("mass_kg", "thrust_n"), "mu_m3ps2": ("mu_m3ps2",),
              "re_m": ("re_m",), "revolutions": ("revolutions",), "days": ("--days",)}
_CHILD = """import resource, runpy, sys
as_b, file_b = int(sys.argv[1]), int(sys.argv[2])
resource.setrlimit(resource.RLIMIT_AS, (as_b, as_b))
resource.setrlimit(resource.RLIMIT_FSIZE, (file_b, file_b))
sys.argv = ["keepsim", *sys.argv[3:]]
runpy.run_module("sim.jobs.cli", run_name="__main__")
"""


def _sizes_scenario() -> dict:
    """The base of ``run`` and ``screen``: 24 satellites of a 550 km Walker 24/3/1 shell, one day, free drift."""
    doc = tomllib.loads(small_scenario(name="sizes", duration_days=1.0, policy="none", max_decay_km=None))
    doc["shells"][0].update(altitude_km=550.0, total=24, planes=3, phasing=1)
    return doc


def _large_shells(count: int, total: int) -> list[dict]:
    shell = {"kind": "walker-delta", "altitude_km": 550.0, "inclination_deg": 53.0, "total": total,
             "planes": 100 if total % 100 == 0 else 1, "phasing": 0}
    return [{**shell, "id_prefix": f"L{k}-"} for k in range(count)]


def _duplicate_of_shell(total: int) -> tuple[list[dict], list[dict]]:
    """One shell of ``total`` satellites in one plane and an explicit satellite with the id of its first one."""
    shell = {"kind": "walker-delta", "altitude_km": 550.0, "inclination_deg": 53.0, "total": total, "planes": 1,
             "phasing": 0}
    sat = {"id": f"P1-S{1:0{max(2, len(str(total)))}d}", "elements": "mean", "altitude_km": 560.0, "e": 0.0,
           "i_deg": 53.0, "raan_deg": 0.0, "argp_deg": 0.0, "mean_anomaly_deg": 0.0}
    return [shell], [sat]


def _run_files(case: dict, work: Path) -> list[str]:
    doc = _sizes_scenario()
    if "duration_days" in case:
        doc["scenario"]["duration_days"] = case["duration_days"]
    if "sample_step_s" in case:
        doc["output"]["sample_step_s"] = case["sample_step_s"]
    if "shells" in case:
        doc["shells"] = _large_shells(case["shells"], case.get("total", MAX_FLEET))
    if "duplicate" in case:
        doc["shells"], doc["satellites"] = _duplicate_of_shell(case["duplicate"])
    (work / "scn.toml").write_text(tomli_w.dumps(doc))
    if case["command"] == "screen":
        return ["screen", str(work / "scn.toml"), "--days", repr(float(case.get("days", 0.01))),
                "--out", str(work / "out")]
    years = ["--years", repr(float(case["years"]))] if "years" in case else []
    return ["run", str(work / "scn.toml"), "--out", str(work / "out"), *years]


def _propagate_files(case: dict, work: Path) -> list[str]:
    doc = propagate_bases()["drag.json"]
    for key in ("duration_s", "output_step_s"):
        if key in case:
            doc[key] = case[key]
    if "satellites" in case:
        one = doc["satellites"][0]
        doc["satellites"] = [{**one, "id": f"S{k}"} for k in range(case["satellites"])]
    (work / "in.json").write_text(json.dumps(doc))
    return ["propagate", str(work / "in.json"), "--out", str(work / "out.csv")]


def _revisit_files(case: dict, work: Path) -> list[str]:
    doc = tomllib.loads(revisit_bases()["revisit_leo200_i65.toml"])
    section = {"thrust_n": "satellite", "mass_kg": "satellite", "mu_m3ps2": "model", "re_m": "model",
               "revolutions": "target"}
    for key, name in section.items():
        if key in case:
            doc.setdefault(name, {})[key] = case[key]
    (work / "case.toml").write_text(tomli_w.dumps(doc))
    return ["revisit", str(work / "case.toml"), "--out", str(work / "out")]


SIZE_FILES = {"run": _run_files, "screen": _run_files, "propagate": _propagate_files, "revisit": _revisit_files}


def _too_big(value: float, limit: float) -> bool:
    return not math.isfinite(value) or value > limit


def must_refuse(case: dict) -> str | None:
    """Why keepsim must refuse the case (beyond a bound it states, :data:`MAX_SPAN_DAYS` ...), or ``None``."""
    from sim.core.plausible import implausible

    cmd = case["command"]
    if cmd in ("run", "screen"):
        span_days = case["years"] * 365.25 if "years" in case else case.get("duration_days", 1.0)
        fleet = case.get("shells", 0) * case.get("total", MAX_FLEET) or case.get("duplicate", -1) + 1 or 24
        rows = fleet * span_days * 86400.0 / case.get("sample_step_s", 300.0) if cmd == "run" else 0.0
        for why, bad in ((f"a span of {span_days:g} days", cmd == "run" and _too_big(span_days, MAX_SPAN_DAYS)),
                         (f"a fleet of {fleet} satellites", fleet > MAX_FLEET), ("a duplicate id", "duplicate" in case),
                         (f"{rows:.3g} sample rows", _too_big(rows, HUGE_ROWS)),
                         (f"a horizon of {case.get('days')} days",
                          cmd == "screen" and not 0 < case.get("days", 0.01) <= MAX_SCREEN_DAYS)):
            if bad:
                return why
        return None
    if cmd == "propagate":
        duration_s, step_s = case.get("duration_s", 600.0), case.get("output_step_s", 60.0)
        rows = case.get("satellites", 2) * duration_s / step_s if step_s > 0 else math.inf
        if _too_big(duration_s, MAX_SPAN_DAYS * 86400.0):
            return f"a duration of {duration_s:g} s"
        return f"{rows:.3g} output rows" if _too_big(rows, HUGE_ROWS) else None
    for key, quantity in (("thrust_n", "thrust_n"), ("mass_kg", "mass_kg"), ("mu_m3ps2", "mu_m3ps2"),
                          ("re_m", "re_m")):
        if key in case and implausible(quantity, case[key]):
            return f"{key} = {case[key]:g}"
    return None


def _rss_b(pid: int) -> int:
    """The resident set of a live process, bytes (0 once it is gone)."""
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, IndexError, ValueError):
        return 0


def _cpu_s(pid: int) -> float:
    """The CPU time (user + system) of a live process, s (0 once it is gone; fields 14 and 15 of ``stat``)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def _watchdog_verdict(pid: int, t0: float, peak_b: int, limit_b: int) -> str | None:
    """Why the watchdog must end the child now (time or memory), or ``None``."""
    if peak_b > limit_b:
        return f"resident set above {limit_b / 2**30:.2f} GiB"
    if _cpu_s(pid) > SIZE_TIME_LIMIT_S:
        return f"no answer within {SIZE_TIME_LIMIT_S:g} s of CPU time"
    if time.monotonic() - t0 > SIZE_WALL_LIMIT_S:
        return f"no answer within {SIZE_WALL_LIMIT_S:g} s"
    return None


def run_watched(argv: list[str], work: Path, env: dict | None = None) -> dict:
    """``keepsim ARGV`` in a child process (its own session) under the time and memory limits
    (:data:`SIZE_TIME_LIMIT_S`, :data:`SIZE_WALL_LIMIT_S`, :data:`SIZE_MEMORY_GROWTH_B`):
    ``{"rc", "signal", "stderr", "seconds", "peak_rss_b", "killed"}`` (``killed``: why the watchdog ended it)."""
    import subprocess
    import sys

    limit_b = SMALL_RUN_RSS_B + SIZE_MEMORY_GROWTH_B
    child_env = {k: v for k, v in os.environ.items() if k not in ("KEEPSIM_DEBUG", "KEEPSIM_FAULT_AT")}
    child_env.update(PYTHONPATH=str(ROOT), **(env or {}))
    t0 = time.monotonic()
    with open(work / "stderr.txt", "wb") as err:
        proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(SIZE_ADDRESS_SPACE_B), str(SIZE_FILE_B), *argv],
                                stdout=subprocess.DEVNULL, stderr=err, env=child_env, cwd=work, start_new_session=True)
        killed, peak = None, 0
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            peak = max(peak, _rss_b(proc.pid))
            if killed is None:
                killed = _watchdog_verdict(proc.pid, t0, peak, limit_b)
                if killed:
                    os.killpg(proc.pid, signal.SIGKILL)
            time.sleep(0.02)
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped by wait4: tell Popen
    return {"rc": proc.returncode if proc.returncode >= 0 else None,
            "signal": -proc.returncode if proc.returncode < 0 else None,
            "stderr": (work / "stderr.txt").read_text(errors="replace"), "seconds": time.monotonic() - t0,
            "peak_rss_b": max(peak, usage.ru_maxrss * 1024), "killed": killed}


def sizes_inputs(commands: tuple = SIZE_COMMANDS):
    """A command and one or two of its size knobs set beyond what it states it does (a few legitimate neighbours
    among them: they must finish, or start, quickly)."""
    beyond = st.sampled_from([math.inf, 1e308, 1e30]) | st.floats(0.01, 30.0).map(lambda u: 10.0**u)
    options = {
        "run": st.one_of(
            beyond.map(lambda f: {"duration_days": MAX_SPAN_DAYS * (1 + f)}),
            beyond.map(lambda f: {"years": 100.0 * (1 + f)}),
            st.sampled_from([1.0, 2.0, 5.0, 3600.0]).map(lambda s: {"duration_days": MAX_SPAN_DAYS,
                                                                    "sample_step_s": s}),
            st.integers(2, 20).map(lambda k: {"shells": k, "total": MAX_FLEET}),
            st.integers(10_000, MAX_FLEET).map(lambda n: {"duplicate": n})),
        "propagate": st.one_of(
            beyond.map(lambda f: {"duration_s": MAX_SPAN_DAYS * 86400.0 * (1 + f)}),
            st.sampled_from([1e-12, 1e-9, 1e-6, 1e-2]).map(lambda s: {"output_step_s": s}),
            st.integers(1_000, MAX_FLEET).map(lambda n: {"satellites": n, "duration_s": 1e9, "output_step_s": 1.0})),
        "revisit": st.one_of(
            beyond.map(lambda f: {"thrust_n": 1e6 * (1 + f)}),
            st.sampled_from([398600.4418, 3.986004418e5 * 1e3, 3.986004418e14 * 1e9]).map(lambda m: {"mu_m3ps2": m}),
            st.sampled_from([6378.137, 6.4]).map(lambda r: {"re_m": r}),
            st.sampled_from([{"thrust_n": 1e6}, {"revolutions": 50}, {"thrust_n": 1e-9, "mass_kg": 1e6}])),
        "screen": st.one_of(beyond.map(lambda f: {"days": MAX_SCREEN_DAYS * (1 + f)}),
                            st.sampled_from([{"days": math.nan}, {"days": 0.01}])),
    }

    @st.composite
    def build(draw):
        cmd = draw(st.sampled_from(commands))
        return json.dumps({"command": cmd, **draw(options[cmd])}).encode()

    return build()


def check_sizes(data: bytes, workdir: Path) -> Outcome:
    """A request for huge work through the CLI in a watched child: within :data:`SIZE_TIME_LIMIT_S` and the memory
    limits, exit 2 with one line ``keepsim <cmd>: ...`` naming the knob, or exit 0 (``run``: the first checkpoint
    reached, ``KEEPSIM_FAULT_AT=flush:1``) only when the work is within what keepsim states (:func:`must_refuse`)."""
    from sim.jobs.rundir import FAULT_EXIT

    case = json.loads(data)
    cmd = case["command"]
    work = Path(workdir) / f"size_{time.monotonic_ns()}"
    work.mkdir(parents=True)
    t0 = time.perf_counter()
    try:
        argv = SIZE_FILES[cmd](case, work)
        res = run_watched(argv, work, {"KEEPSIM_FAULT_AT": "flush:1"} if cmd == "run" else None)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    label = f"{cmd} {json.dumps({k: v for k, v in case.items() if k != 'command'})}"
    growth = res["peak_rss_b"] - SMALL_RUN_RSS_B
    if res["killed"] or res["signal"]:
        why = res["killed"] or f"ended by signal {res['signal']}"
        return _fail("sizes", f"{label}: {why}; stderr {res['stderr'].strip()[-300:]!r}", t0, data)
    if growth > SIZE_MEMORY_GROWTH_B:
        return _fail("sizes", f"{label}: peak resident set {res['peak_rss_b'] / 2**30:.2f} GiB", t0, data)
    if res["rc"] == 2:
        lines = res["stderr"].rstrip("\n").split("\n")
        line = lines[0]
        names = {n for k in case if k in KNOB_NAMES for n in KNOB_NAMES[k]}
        if len(lines) != 1 or not line.startswith(f"keepsim {cmd}: ") or "internal error" in line or not any(
                n in line for n in names):
            return _fail("sizes", f"{label}: exit 2 but not one line naming {sorted(names)}: {res['stderr'][:400]!r}",
                         t0, data)
        return Outcome("sizes", "rejected", f"{label}: {line}", time.perf_counter() - t0)
    if res["rc"] in (0, FAULT_EXIT if cmd == "run" else 0):
        refuse = must_refuse(case)
        if refuse:
            return _fail("sizes", f"{label}: accepted {refuse} (exit {res['rc']} in {res['seconds']:.1f} s)", t0,
                         data)
        return Outcome("sizes", "accepted", f"{label}: exit {res['rc']} in {res['seconds']:.1f} s",
                       time.perf_counter() - t0)
    return _fail("sizes", f"{label}: exit {res['rc']}: {res['stderr'].strip()[-400:]!r}", t0, data)


#: The hangs and blow-ups issue 17 found, as ``sizes`` cases: each must now be refused, quickly.
ISSUE_SIZE_CASES = (
    {"command": "screen", "days": math.inf}, {"command": "screen", "days": 1e9},
    {"command": "propagate", "duration_s": 1e308}, {"command": "propagate", "duration_s": 1000 * 365.25 * 86400.0},
    {"command": "revisit", "thrust_n": 1e12}, {"command": "revisit", "mu_m3ps2": 398600.4418},
    {"command": "run", "shells": 11, "total": MAX_FLEET}, {"command": "run", "duplicate": MAX_FLEET - 1},
    {"command": "run", "duration_days": MAX_SPAN_DAYS, "sample_step_s": 1.0},
)

CHECKS.update({"units": check_units, "sizes": check_sizes})
#: The unit-mistake and size classes of issue 17 (:func:`units_inputs`, :func:`sizes_inputs`).
INPUT_CLASS_TARGETS = ("units", "sizes")


def input_class_strategies(workdir: Path) -> dict:
    """The input strategies of :data:`INPUT_CLASS_TARGETS`."""
    return {"units": units_inputs(Path(workdir)), "sizes": sizes_inputs()}


#: The class of issue 17 each target fuzzes (the campaign's counts are given by class).
CLASS_OF_TARGET = {**dict.fromkeys(TARGETS, "mutated inputs"), "outpath": "output paths",
                   "nested": "nested documents", "finalize": "kill and resume", "units": "unit mistakes",
                   "sizes": "hangs and memory"}


def subclass(target: str, data: bytes) -> str | None:
    """The reader or command of a ``units``, ``nested`` or ``sizes`` input (``None`` for the other targets)."""
    if target in ("units", "nested"):
        return json.loads(data.partition(b"\n")[0])["target"]
    return json.loads(data)["command"] if target == "sizes" else None
