"""``keepsim propagate INPUT.json --out OUT.csv``: propagate the input's satellites to a CSV ephemeris.

Satellites stop at the re-entry altitude (the surface stop of :mod:`sim.io.propagate_input`): their rows end at the
last output time above it and each gets one line on stderr; a re-entry is an outcome, not an error (exit 0). A
satellite that fails numerically keeps NaN rows and makes the exit code 1.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from sim.core.errors import KeepsimError
from sim.forces.atmosphere import make_atmosphere
from sim.io.propagate_input import MIN_INPUT_ALTITUDE_M, load_propagate_input, write_states_csv
from sim.jobs.outpaths import check_output_file
from sim.propagation.fleet import ForceModel, Trajectory, propagate_states
from sim.propagation.numerical import STATUS_OK, STATUS_REENTERED


def _make_atmosphere(spec: dict | None, epoch, source: str, path: str = "force_model.drag.atmosphere",
                     base_dir=None):
    if spec is None:
        return None

    return make_atmosphere(spec, epoch, source, path=path, base_dir=base_dir)


def _rows_kept(traj: Trajectory) -> np.ndarray:
    """Output times written per satellite (n,): a re-entered satellite's up to its last one above the floor."""
    finite = np.all(np.isfinite(traj.state_eci), axis=2)  # (n, k)
    first_nan = np.where(finite.all(axis=1), finite.shape[1], np.argmin(finite, axis=1))
    return np.where(traj.status == STATUS_REENTERED, first_nan, finite.shape[1])


def _report_reentries(ids, traj: Trajectory, n_rows: np.ndarray) -> None:
    """One stderr line per re-entered satellite: when it was found below the floor, its last row (the first row,
    the input state, is always above it)."""
    for i in np.flatnonzero(traj.status == STATUS_REENTERED):
        print(f"keepsim propagate: satellite {ids[i]} re-entered: found below {MIN_INPUT_ALTITUDE_M / 1e3:g} km "
              f"at t = {traj.t_stop_s[i]:g} s (rows end at t = {traj.t_s[n_rows[i] - 1]:g} s)", file=sys.stderr)


def propagate_main(args: argparse.Namespace) -> int:
    """``keepsim propagate INPUT.json --out OUT.csv``."""

    check_output_file(args.out, "--out")
    job = load_propagate_input(args.input)
    atmosphere = _make_atmosphere(job.atmosphere_spec, job.epoch, Path(args.input).name,
                                  base_dir=Path(args.input).resolve().parent)
    force = ForceModel(job.earth, atmosphere, tol=job.tol, third_body=job.third_body, srp=job.srp, epoch=job.epoch)
    t_out = job.output_times_s()
    traj = propagate_states(force, job.state_eci, t_out, job.mass_kg, job.cd_area_m2, cr_area_m2=job.cr_area_m2,
                            floor_altitude_m=MIN_INPUT_ALTITUDE_M)
    n_rows = _rows_kept(traj)
    failed = [job.ids[i] for i in range(len(job.ids)) if traj.status[i] not in (STATUS_OK, STATUS_REENTERED)]
    out = Path(args.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_states_csv(out, job.ids, t_out, traj.state_eci, n_rows)
    except OSError as exc:
        raise KeepsimError(f"{out}: cannot write output: {exc.strerror}") from None
    _report_reentries(job.ids, traj, n_rows)
    if failed:
        print(f"keepsim propagate: {len(failed)} satellite(s) failed numerically (rows are NaN): "
              + ", ".join(failed[:10]), file=sys.stderr)
        return 1
    return 0
