"""The full fuzz campaign: mutated scenario, ``keepsim propagate``, ``keepsim pc`` and ``keepsim revisit`` inputs,
and the classes of issue 17: output paths (``outpath``), deeply nested documents (``nested``), runs killed at a
named step, finalisation included, then resumed (``finalize``), unit mistakes (``units``) and requests for huge
work under a time and memory watchdog (``sizes``).

Runs ``--per-target`` random inputs per target (default 300; ``finalize`` trials are whole runs and ``sizes`` trials
child processes of several seconds, so they have their own counts, ``--finalize-trials``, default 40, and
``--sizes-trials``, default 60) through the harness of ``tests/fuzz_harness.py`` (its docstring gives the oracles)
and prints, per class and target, the inputs tried, how many were accepted and rejected with a proper message, the
new failures (``FAIL``: an unhandled exception, exit code 1, a message that names no field, a hang, a memory
blow-up, an accepted implausible value or huge request, or an accepted scenario with non-finite states) and the
known, reported ones (``KNOWN``); then the same counts by reader or command for ``units``, ``nested`` and
``sizes``, and the first input of each distinct failure. ``--all-unit-mistakes`` runs the whole (finite) space
of ``units`` once instead of a random sample. Exit code 1 if there was a new failure. Memory is capped
(``--max-memory-gb``) so that an input asking for a huge array fails fast.

    PYTHONPATH=. python benchmarks/fuzz.py [--per-target 300] [--finalize-trials 40] [--sizes-trials 60]
                                           [--all-unit-mistakes] [--seed 0] [--targets scenario,pc,outpath]
                                           [--real-propagation] [--save-failures DIR]
"""

from __future__ import annotations

import argparse
import collections
import re
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import fuzz_harness as fh  # noqa: E402
from hypothesis import HealthCheck, Phase, given, seed, settings  # noqa: E402

ALL_TARGETS = fh.TARGETS + fh.LIFECYCLE_TARGETS + fh.INPUT_CLASS_TARGETS
STATUSES = ("accepted", "rejected", "FAIL", "KNOWN")


def _signature(detail: str, work: Path) -> str:
    """A failure's kind: its first line without paths and numbers (groups repeats of one problem)."""
    first = detail.split("\n")[0].replace(str(work), "DIR")
    return re.sub(r"0x[0-9a-f]+|\d+(\.\d+)?(e[+-]?\d+)?", "N", first)[:140]


def campaign(target: str, n: int, work: Path, rng_seed: int, real_propagation: bool,
             inputs: list[bytes] | None = None) -> dict:
    """``n`` random inputs of ``target`` (or every one of ``inputs``) through its check: counts and failures."""
    strategy = {**fh.strategies(work), **fh.lifecycle_strategies(work), **fh.input_class_strategies(work)}[target]
    check = fh.CHECKS[target]
    counts, by_sub, slowest = collections.Counter(), collections.defaultdict(collections.Counter), []
    failures: dict[str, tuple[str, bytes, str]] = {}

    def record(data):
        out = check(data, work, real_propagation) if target == "propagate" else check(data, work)
        counts[out.status] += 1
        sub = fh.subclass(target, data)
        if sub is not None:
            by_sub[sub][out.status] += 1
        slowest.append(out.seconds)
        if not out.ok or out.status == "KNOWN":
            failures.setdefault(_signature(out.detail, work), (out.status, data, out.detail))

    @seed(rng_seed)
    @settings(max_examples=n, deadline=None, database=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(strategy)
    def one(data):
        record(data)

    t0 = time.perf_counter()
    if inputs is None:
        one()
    else:
        for data in inputs:
            record(data)
    return {"counts": counts, "by_sub": by_sub, "failures": failures, "wall_s": time.perf_counter() - t0,
            "max_s": max(slowest, default=0.0)}


def _row(name: str, c: collections.Counter, extra: str = "") -> str:
    return f"{name:<28}{sum(c.values()):>8}" + "".join(f"{c[s]:>10}" for s in STATUSES) + extra


def _trials(args, target: str) -> int:
    return {"finalize": args.finalize_trials, "sizes": args.sizes_trials}.get(target, args.per_target)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-target", type=int, default=300, help="mutated inputs per target (default 300)")
    ap.add_argument("--finalize-trials", type=int, default=40,
                    help="killed-and-resumed runs of the finalize target (default 40)")
    ap.add_argument("--sizes-trials", type=int, default=60,
                    help="watched child processes of the sizes target (default 60)")
    ap.add_argument("--all-unit-mistakes", action="store_true",
                    help="units: every mistake of every value of every base once, instead of --per-target random")
    ap.add_argument("--seed", type=int, default=0, help="hypothesis seed (default 0)")
    ap.add_argument("--targets", default=",".join(ALL_TARGETS), help="comma-separated subset of the targets")
    ap.add_argument("--real-propagation", action="store_true",
                    help="run the integrator for accepted propagate inputs (default: a stub)")
    ap.add_argument("--max-memory-gb", type=float, default=6.0, help="address-space cap (default 6 GB)")
    ap.add_argument("--save-failures", metavar="DIR", help="write the first input of each failure there")
    args = ap.parse_args(argv)
    if args.max_memory_gb > 0:
        cap = int(args.max_memory_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap, resource.getrlimit(resource.RLIMIT_AS)[1]))
    targets = [t.strip() for t in args.targets.split(",") if t.strip()]
    unknown = sorted(set(targets) - set(ALL_TARGETS))
    if unknown:
        ap.error(f"--targets: unknown {unknown}; choose from {', '.join(ALL_TARGETS)}")
    results = {}
    with tempfile.TemporaryDirectory(prefix="keepsim-fuzz-") as tmp:
        for k, target in enumerate(targets):
            work = Path(tmp) / target
            work.mkdir()
            every = fh.every_unit_input(work) if target == "units" and args.all_unit_mistakes else None
            results[target] = campaign(target, _trials(args, target), work, args.seed + k, args.real_propagation,
                                       every)
    print(f"{'class / target':<28}{'inputs':>8}" + "".join(f"{s:>10}" for s in STATUSES) + f"{'wall_s':>8}{'max_s':>8}")
    by_class = collections.defaultdict(collections.Counter)
    for target, r in results.items():
        by_class[fh.CLASS_OF_TARGET[target]].update(r["counts"])
        print(_row(f"{fh.CLASS_OF_TARGET[target]} / {target}", r["counts"], f"{r['wall_s']:>8.1f}{r['max_s']:>8.2f}"))
    print("\nby class")
    for name, c in by_class.items():
        print(_row(name, c))
    total = sum(by_class.values(), collections.Counter())
    print(_row("all", total))
    subs = [(t, sub, c) for t, r in results.items() for sub, c in sorted(r["by_sub"].items())]
    if subs:
        print("\nby reader or command")
        for target, sub, c in subs:
            print(_row(f"{target} / {sub}", c))
    print(f"\nnew failures: {total['FAIL']}")
    for target, r in results.items():
        for i, (sig, (status, data, detail)) in enumerate(r["failures"].items()):
            print(f"\n[{status}] {target}: {sig}\n  input (first 300 bytes): {data[:300]!r}")
            if status == "FAIL":
                print("  " + detail.replace("\n", "\n  ")[:1500])
            if args.save_failures:
                out = Path(args.save_failures)
                out.mkdir(parents=True, exist_ok=True)
                (out / f"{target}_{i}_{status.lower()}.bin").write_bytes(data)
    for target, rx, inp, what in fh.KNOWN_ISSUES:
        print(f"\nknown issue ({target}; detail /{rx}/, input /{inp}/): {what}")
    return 1 if total["FAIL"] else 0


if __name__ == "__main__":
    sys.exit(main())
