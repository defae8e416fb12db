"""The ``keepsim`` command line: the parser (:mod:`sim.jobs.arguments`), one handler per command, and the
one way errors reach the user.

Every subcommand validates its input and reports problems as one line on stderr with exit code 2;
unexpected failures exit with 1 and a short message (``KEEPSIM_DEBUG=1`` shows the traceback).

Handlers are named in :data:`COMMANDS` (``"module:function"``) and imported when their command runs: a
documented lazy load, like the policy registry, so that ``keepsim propagate`` loads the propagator and not
the engine, the conjunction code, pandas or Dask (``keepsim --help`` starts in ~0.05 s instead of ~1.8 s).
``tests/test_architecture.py`` checks that every entry resolves.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

from sim.core.errors import KeepsimError
from sim.io.text import nesting_message
from sim.jobs.arguments import build_parser

EXIT_BAD_INPUT = 2

#: command -> its handler, ``"module:function"`` taking the parsed ``argparse.Namespace`` and returning the
#: exit code.
COMMANDS = {
    "propagate": "sim.jobs.propagate:propagate_main",
    "pc": "sim.jobs.pc:pc_main",
    "run": "sim.jobs.run:run_main",
    "replay": "sim.jobs.run:replay_main",
    "compare": "sim.jobs.compare:compare_main",
    "revisit": "sim.jobs.revisit:revisit_main",
    "screen": "sim.jobs.screen:screen_main",
    "export": "sim.jobs.export:export_main",
    "sweep": "sim.jobs.sweep:sweep_main",
    "demo": "sim.jobs.demo:run_demo",
}


def command_handler(command: str) -> Callable[[argparse.Namespace], int]:
    """The handler of ``command`` (imports its job module: see the module docstring)."""
    module, _, name = COMMANDS[command].partition(":")
    return getattr(importlib.import_module(module), name)


#: The input file argument of each command and whether it is TOML (for the nesting error).
_INPUTS = {"propagate": ("input", False), "pc": ("case", False), "revisit": ("case", True), "run": ("scenario", True),
           "screen": ("scenario", True), "compare": ("scenario", True), "sweep": ("scenario", True)}


def _nesting_error(args: argparse.Namespace) -> str:
    """The message for a document too deeply nested for the parser (a RecursionError), in the format of the
    command's other syntax errors, naming the file."""

    attr, toml = _INPUTS.get(args.command, (None, True))
    src = getattr(args, attr, None) if attr else None
    if src is None:
        return "an input document is nested too deeply to be read"
    line, message = nesting_message(src, toml=toml)
    if args.command == "propagate":
        return f"{Path(src).name}:{line}: invalid JSON: {message}"
    if args.command == "pc":
        return f"{src}: not valid JSON ({message.replace(f' (at line {line}', f' at line {line}').rstrip(')')})"
    if args.command == "revisit":
        return f"{Path(src).name}:{line}: TOML syntax: {message}"
    return f"{src}:{line}: toml: {message}"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    t0 = time.perf_counter()
    try:
        rc = command_handler(args.command)(args)
    except (KeepsimError, ValueError) as exc:
        print(f"keepsim {args.command}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RecursionError:
        print(f"keepsim {args.command}: {_nesting_error(args)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"keepsim {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - last-resort guard: one line, never a traceback
        if os.environ.get("KEEPSIM_DEBUG"):
            raise
        print(f"keepsim {args.command}: internal error: {type(exc).__name__}: {exc} "
              f"(set KEEPSIM_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1
    if os.environ.get("KEEPSIM_TIMING"):
        print(f"keepsim {args.command}: {time.perf_counter() - t0:.3f} s", file=sys.stderr)
    return rc


if __name__ == "__main__":
    sys.exit(main())
