"""``keepsim pc CASE.json`` or ``keepsim pc --cdm FILE ...``: the probability of collision as JSON lines."""

from __future__ import annotations

import argparse
import json
import sys

from sim.conjunction.pc import pc_from_case_file, pc_from_cdm_file
from sim.core.errors import KeepsimError


def pc_main(args: argparse.Namespace) -> int:
    """``keepsim pc CASE.json`` or ``keepsim pc --cdm FILE.cdm ...``: 2-D probability of collision as JSON."""
    if getattr(args, "cdm", None):
        if args.case is not None:
            raise KeepsimError("give either CASE.json or --cdm FILE, not both")
        for path in args.cdm:
            doc = pc_from_cdm_file(path, hbr_m=args.hbr_m, method=args.method, strict=not args.lenient)
            for w in doc["warnings"]:
                print(f"keepsim pc: warning: {w}", file=sys.stderr)
            print(json.dumps(doc))
        return 0
    if args.case is None:
        raise KeepsimError("give a conjunction CASE.json or --cdm FILE.cdm")
    if args.hbr_m is not None or args.lenient or args.method != "foster":
        raise KeepsimError("--hbr-m, --method and --lenient apply to --cdm (CASE.json gives its own hbr_m, method)")

    print(json.dumps(pc_from_case_file(args.case)))
    return 0
