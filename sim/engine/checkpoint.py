"""Checkpoints: everything that changes during a run, saved so ``keepsim run --resume`` is exact.

One ``checkpoint.npz`` (written to a temporary name, then renamed) holds the fleet's dynamic arrays,
the density fits, burns in progress, the event queue, every random generator's state, the policy's
own state, how many table parts the recorders had committed and the size and SHA-256 of each of those
parts. It is read with ``allow_pickle=False``: nothing in it is executed. A checkpoint also stores a
fingerprint of the resolved scenario and refuses to resume a different one.

A damaged checkpoint (truncated, garbage, another format, fields missing) is a :class:`KeepsimError`
naming the file, never the reader's own exception; :func:`verify_parts` checks, before anything is
simulated, that every part the checkpoint covers is there with its recorded checksum.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from sim.core.errors import KeepsimError
from sim.engine.events import EventQueue

CHECKPOINT_NAME = "checkpoint.npz"
FORMAT_VERSION = 2  # 2: the parts manifest (rows and SHA-256 of every committed part)
_DAMAGED = "the run directory is damaged and cannot be resumed exactly; start the run again with --overwrite"


def fingerprint(resolved: dict) -> str:
    """Stable hash of a resolved scenario (plus run options)."""
    return hashlib.sha256(json.dumps(resolved, sort_keys=True, default=str).encode()).hexdigest()


def _rng_state(gens) -> list:
    return [g.bit_generator.state for g in gens]


def _set_rng_state(gens, states) -> None:
    for g, s in zip(gens, states, strict=True):
        g.bit_generator.state = s


def save_checkpoint(sim, out_dir: str | Path, recorder_seq: dict, fp: str, extra: dict | None = None,
                    parts: dict | None = None) -> Path:
    """Write the checkpoint of ``sim`` (a :class:`sim.engine.simulation.Simulation`) under ``out_dir``.

    ``parts``: ``{file name: {"rows": n, "sha256": hex}}`` of every committed part (what
    :meth:`sim.record.parquet.ParquetRecorder.manifest` gives), checked by :func:`verify_parts` on resume.
    """
    out = Path(out_dir) / CHECKPOINT_NAME
    f = sim.fleet
    arrays = {f"fleet_{name}": np.asarray(getattr(f, name)) for name in f.DYNAMIC}
    arrays.update({f"fit_{k}": v for k, v in sim.fit.items()})
    arrays.update({f"burn_{k}": v for k, v in sim.burn.items()})
    arrays["burning"] = sim.burning
    arrays["pending_until_ns"] = sim.pending_until_ns
    arrays["t_sat_ns"] = sim.t_sat_ns
    meta = {
        "format": FORMAT_VERSION, "fingerprint": fp, "t_ns": int(sim.t_ns), "n_samples": int(sim.n_samples),
        "queue": sim.queue.snapshot(), "burn_meta": {str(k): v for k, v in sim.burn_meta.items()},
        "missed_done": [list(x) for x in sorted(sim.missed_done)],
        "rng_exec": _rng_state(sim.rng_exec), "rng_nav": _rng_state(sim.rng_nav),
        "rng_fault": _rng_state(sim.rng_fault),
        "policy_state": sim.policy.get_state() if hasattr(sim.policy, "get_state") else {},
        "task_states": [t.get_state() if hasattr(t, "get_state") else {} for t in sim.tasks],
        "recorder_seq": recorder_seq, "extra": extra or {}, "parts": parts or {},
    }
    arrays["meta_json"] = np.array(json.dumps(meta, default=_json_default))
    tmp = out.with_name(out.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    with open(tmp, "rb") as fh:  # on disk before it replaces the previous checkpoint
        os.fsync(fh.fileno())
    os.replace(tmp, out)
    return out


def _json_default(obj):
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON-serialisable in a checkpoint: {type(obj).__name__}")


def load_checkpoint(out_dir: str | Path) -> tuple[dict, dict]:
    """Read a checkpoint: ``(arrays, meta)``; raises :class:`KeepsimError` naming the file if it is missing,
    truncated, not a keepsim checkpoint or of another format version."""
    path = Path(out_dir) / CHECKPOINT_NAME
    if not path.exists():
        raise KeepsimError(f"{path}: no checkpoint to resume from")
    try:
        with np.load(path, allow_pickle=False) as data:
            if not hasattr(data, "files") or "meta_json" not in data.files:
                raise KeepsimError(f"{path}: not a keepsim checkpoint (no run state in it); {_DAMAGED}")
            arrays = {k: data[k] for k in data.files}
    except KeepsimError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zipfile.LargeZipFile) as exc:
        # never the reader's text: numpy's advice about pickle does not apply to a damaged file
        what = "truncated" if isinstance(exc, EOFError | zipfile.BadZipFile) else "unreadable"
        raise KeepsimError(f"{path}: {what} or corrupt checkpoint (not a complete keepsim checkpoint); "
                           f"{_DAMAGED}") from None
    try:
        meta = json.loads(str(arrays.pop("meta_json")))
    except (ValueError, RecursionError):
        raise KeepsimError(f"{path}: corrupt checkpoint (its run state is not valid JSON); {_DAMAGED}") from None
    if not isinstance(meta, dict):
        raise KeepsimError(f"{path}: corrupt checkpoint (its run state is not a JSON object); {_DAMAGED}")
    if meta.get("format") != FORMAT_VERSION:
        raise KeepsimError(f"{path}: checkpoint format {meta.get('format')!r} is not {FORMAT_VERSION} (written by "
                           "another keepsim version); start the run again with --overwrite")
    for key, kind in (("fingerprint", str), ("t_ns", int), ("n_samples", int), ("recorder_seq", dict),
                      ("parts", dict), ("extra", dict)):
        if not isinstance(meta.get(key), kind) or isinstance(meta.get(key), bool):
            raise KeepsimError(f"{path}: corrupt checkpoint (field {key!r} missing or of the wrong type); {_DAMAGED}")
    return arrays, meta


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def verify_parts(out_dir: str | Path, meta: dict) -> None:
    """Check that every table part a checkpoint covers is present, with its recorded SHA-256.

    The count per table must match ``recorder_seq`` (parts ``<table>-000000`` .. ``<table>-<n-1>``). Raises
    :class:`KeepsimError` naming the first missing or changed part.
    """
    parts_dir = Path(out_dir) / "parts"
    manifest = meta["parts"]
    for table, n in sorted(meta["recorder_seq"].items()):
        names = [f"{table}-{k:06d}.parquet" for k in range(int(n))]
        for name in names:
            entry = manifest.get(name)
            path = parts_dir / name
            if not isinstance(entry, dict) or not isinstance(entry.get("sha256"), str):
                raise KeepsimError(f"{Path(out_dir) / CHECKPOINT_NAME}: corrupt checkpoint (no checksum for "
                                   f"part {name}); {_DAMAGED}")
            if not path.is_file():
                raise KeepsimError(f"{path}: table part missing (the checkpoint covers {n} {table} parts); "
                                   f"{_DAMAGED}")
            if file_sha256(path) != entry["sha256"]:
                raise KeepsimError(f"{path}: table part changed or truncated since the checkpoint (checksum "
                                   f"mismatch); {_DAMAGED}")


def restore_simulation(sim, arrays: dict, meta: dict, path: str | Path = CHECKPOINT_NAME) -> None:
    """Put a freshly built simulation (same scenario) back into the checkpointed state.

    A checkpoint whose arrays or state do not fit the simulation (edited, or damaged in a way the checks of
    :func:`load_checkpoint` cannot see) is a :class:`KeepsimError` naming ``path``.
    """
    try:
        _restore(sim, arrays, meta)
    except (KeyError, ValueError, TypeError, IndexError, AttributeError) as exc:
        raise KeepsimError(f"{path}: corrupt checkpoint (its state does not fit this scenario: "
                           f"{type(exc).__name__}); {_DAMAGED}") from None


def _restore(sim, arrays: dict, meta: dict) -> None:
    f = sim.fleet
    for name in f.DYNAMIC:
        value = np.array(arrays[f"fleet_{name}"])
        if value.shape != np.shape(getattr(f, name)):
            raise ValueError(f"fleet_{name} has shape {value.shape}")
        setattr(f, name, value)
    for k in sim.fit:
        sim.fit[k] = np.array(arrays[f"fit_{k}"])
    for k in sim.burn:
        sim.burn[k] = np.array(arrays[f"burn_{k}"])
    sim.burning = np.array(arrays["burning"])
    sim.pending_until_ns = np.array(arrays["pending_until_ns"])
    sim.t_sat_ns = np.array(arrays["t_sat_ns"])
    sim.t_ns = int(meta["t_ns"])
    sim.n_samples = int(meta["n_samples"])
    sim.queue = EventQueue.restore(meta["queue"])
    sim.burn_meta = {int(k): v for k, v in meta["burn_meta"].items()}
    sim.missed_done = {tuple(x) for x in meta["missed_done"]}
    _set_rng_state(sim.rng_exec, meta["rng_exec"])
    _set_rng_state(sim.rng_nav, meta["rng_nav"])
    _set_rng_state(sim.rng_fault, meta["rng_fault"])
    if hasattr(sim.policy, "set_state"):
        sim.policy.set_state(meta["policy_state"])
    for task, state in zip(sim.tasks, meta.get("task_states", []), strict=False):
        if hasattr(task, "set_state"):
            task.set_state(state)
