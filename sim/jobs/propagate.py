"""``keepsim propagate INPUT.json --out OUT.csv``: propagate the input's satellites to a CSV ephemeris."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sim.core.errors import KeepsimError
from sim.forces.atmosphere import make_atmosphere
from sim.io.propagate_input import load_propagate_input, write_states_csv
from sim.jobs.outpaths import check_output_file
from sim.propagation.fleet import ForceModel, propagate_states


def _make_atmosphere(spec: dict | None, epoch, source: str, path: str = "force_model.drag.atmosphere",
                     base_dir=None):
    if spec is None:
        return None

    return make_atmosphere(spec, epoch, source, path=path, base_dir=base_dir)


def propagate_main(args: argparse.Namespace) -> int:
    """``keepsim propagate INPUT.json --out OUT.csv``."""

    check_output_file(args.out, "--out")
    job = load_propagate_input(args.input)
    atmosphere = _make_atmosphere(job.atmosphere_spec, job.epoch, Path(args.input).name,
                                  base_dir=Path(args.input).resolve().parent)
    force = ForceModel(job.earth, atmosphere, tol=job.tol, third_body=job.third_body, srp=job.srp, epoch=job.epoch)
    t_out = job.output_times_s()
    traj = propagate_states(force, job.state_eci, t_out, job.mass_kg, job.cd_area_m2, cr_area_m2=job.cr_area_m2)
    failed = [job.ids[i] for i in range(len(job.ids)) if traj.status[i] != 0]
    out = Path(args.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_states_csv(out, job.ids, t_out, traj.state_eci)
    except OSError as exc:
        raise KeepsimError(f"{out}: cannot write output: {exc.strerror}") from None
    if failed:
        print(f"keepsim propagate: {len(failed)} satellite(s) failed numerically (rows are NaN): "
              + ", ".join(failed[:10]), file=sys.stderr)
        return 1
    return 0
