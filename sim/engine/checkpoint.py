"""Checkpoints: everything that changes during a run, saved so ``keepsim run --resume`` is exact.

One ``checkpoint.npz`` (written to a temporary name, then renamed) holds the engine's whole state
(:class:`sim.engine.state.EngineState`, field by field as each field's codec says: arrays under
``state.<field>[.<part>]``, the rest as JSON under ``"state"``), how many table parts the recorders had
committed and the size and SHA-256 of each of those parts. It is read with ``allow_pickle=False``: nothing
in it is executed. A checkpoint also stores a fingerprint of the resolved scenario and refuses to resume a
different one, and a format version: a checkpoint of another version (one written before the state was one
object, say) is refused with the advice to start again.

A damaged checkpoint (truncated, garbage, another format, fields missing) is a :class:`KeepsimError`
naming the file, never the reader's own exception; :func:`verify_parts` checks, before anything is
simulated, that every part the checkpoint covers is there with its recorded checksum.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from dataclasses import fields
from pathlib import Path

import numpy as np

from sim.core.errors import KeepsimError
from sim.engine.events import EventQueue
from sim.engine.state import EngineState

CHECKPOINT_NAME = "checkpoint.npz"
FORMAT_VERSION = 4  # 2: the parts manifest (rows and SHA-256 of every committed part); 3: one engine state;
#                     4: the fleet's exhausted_ns
_DAMAGED = "the run directory is damaged and cannot be resumed exactly; start the run again with --overwrite"


def fingerprint(resolved: dict) -> str:
    """Stable hash of a resolved scenario (plus run options)."""
    return hashlib.sha256(json.dumps(resolved, sort_keys=True, default=str).encode()).hexdigest()


def save_checkpoint(sim, out_dir: str | Path, recorder_seq: dict, fp: str, extra: dict | None = None,
                    parts: dict | None = None) -> Path:
    """Write the checkpoint of ``sim`` (a :class:`sim.engine.simulation.Simulation`: its ``state``) under
    ``out_dir``.

    ``parts``: ``{file name: {"rows": n, "sha256": hex}}`` of every committed part (what
    :meth:`sim.record.parquet.ParquetRecorder.manifest` gives), checked by :func:`verify_parts` on resume.
    """
    out = Path(out_dir) / CHECKPOINT_NAME
    arrays: dict[str, np.ndarray] = {}
    state: dict = {}
    for fd in fields(EngineState):
        _SAVE[fd.metadata["codec"]](f"state.{fd.name}", getattr(sim.state, fd.name), arrays, state, fd.name)
    meta = {"format": FORMAT_VERSION, "fingerprint": fp, "state": state, "recorder_seq": recorder_seq,
            "extra": extra or {}, "parts": parts or {}}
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
    # every version's run state has a fingerprint: without one it is damaged, whatever its format says
    _check_field(path, meta, "fingerprint", str)
    if meta.get("format") != FORMAT_VERSION:
        raise KeepsimError(f"{path}: checkpoint format {meta.get('format')!r} is not {FORMAT_VERSION} (written by "
                           "another keepsim version); start the run again with --overwrite")
    for key, kind in (("state", dict), ("recorder_seq", dict), ("parts", dict), ("extra", dict)):
        _check_field(path, meta, key, kind)
    return arrays, meta


def _check_field(path: Path, meta: dict, key: str, kind: type) -> None:
    if not isinstance(meta.get(key), kind) or isinstance(meta.get(key), bool):
        raise KeepsimError(f"{path}: corrupt checkpoint (field {key!r} missing or of the wrong type); {_DAMAGED}")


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
    for fd in fields(EngineState):
        _LOAD[fd.metadata["codec"]](sim.state, fd.name, f"state.{fd.name}", arrays, meta["state"])


# ---------------------------------------------------------------------- codecs (see sim.engine.state)
# save(key, value, arrays, json, name): put ``value`` into the npz ``arrays`` (under ``key``) or ``json`` (under
# ``name``); load(state, name, key, arrays, json): set the field ``name`` of ``state`` back, in place where the
# components hold the object (the fleet, the generators, the policy).

def _save_fleet(key, fleet, arrays, js, name):
    for part in fleet.DYNAMIC:
        arrays[f"{key}.{part}"] = np.asarray(getattr(fleet, part))


def _load_fleet(state, name, key, arrays, js):
    fleet = getattr(state, name)
    for part in fleet.DYNAMIC:
        setattr(fleet, part, _array_like(arrays[f"{key}.{part}"], getattr(fleet, part), f"{key}.{part}"))


def _save_int(key, value, arrays, js, name):
    js[name] = int(value)


def _load_int(state, name, key, arrays, js):
    value = js[name]
    if not isinstance(value, int) or isinstance(value, bool):
        raise TypeError(f"{name}: expected an integer")
    setattr(state, name, value)


def _save_array(key, value, arrays, js, name):
    arrays[key] = value


def _load_array(state, name, key, arrays, js):
    setattr(state, name, _array_like(arrays[key], getattr(state, name), key))


def _save_arrays(key, record, arrays, js, name):
    for fd in fields(record):
        arrays[f"{key}.{fd.name}"] = getattr(record, fd.name)


def _load_arrays(state, name, key, arrays, js):
    record = getattr(state, name)  # a record of per-satellite arrays, restored in place
    for fd in fields(record):
        current = getattr(record, fd.name)
        current[...] = _array_like(arrays[f"{key}.{fd.name}"], current, f"{key}.{fd.name}")


def _save_json(key, value, arrays, js, name):
    js[name] = {str(k): v for k, v in value.items()}


def _load_json(state, name, key, arrays, js):
    setattr(state, name, {int(k): v for k, v in js[name].items()})


def _save_pairs(key, value, arrays, js, name):
    js[name] = [list(x) for x in sorted(value)]


def _load_pairs(state, name, key, arrays, js):
    setattr(state, name, {tuple(x) for x in js[name]})


def _save_queue(key, queue, arrays, js, name):
    js[name] = queue.snapshot()


def _load_queue(state, name, key, arrays, js):
    setattr(state, name, EventQueue.restore(js[name]))


def _save_rngs(key, streams, arrays, js, name):
    js[name] = {fd.name: [g.bit_generator.state for g in getattr(streams, fd.name)] for fd in fields(streams)}


def _load_rngs(state, name, key, arrays, js):
    streams = getattr(state, name)
    for fd in fields(streams):
        for g, s in zip(getattr(streams, fd.name), js[name][fd.name], strict=True):
            g.bit_generator.state = s


def _save_handle(key, obj, arrays, js, name):
    js[name] = obj.get_state() if hasattr(obj, "get_state") else {}


def _load_handle(state, name, key, arrays, js):
    obj = getattr(state, name)
    if hasattr(obj, "set_state"):
        obj.set_state(js[name])


def _save_handles(key, objs, arrays, js, name):
    js[name] = [t.get_state() if hasattr(t, "get_state") else {} for t in objs]


def _load_handles(state, name, key, arrays, js):
    for obj, saved in zip(getattr(state, name), js[name], strict=True):
        if hasattr(obj, "set_state"):
            obj.set_state(saved)


def _array_like(saved: np.ndarray, current: np.ndarray, key: str) -> np.ndarray:
    """A restored array, refused (ValueError) unless it has the shape of the one it replaces."""
    value = np.array(saved)
    if value.shape != np.shape(current):
        raise ValueError(f"{key} has shape {value.shape}")
    return value


_SAVE = {"fleet": _save_fleet, "int": _save_int, "array": _save_array, "arrays": _save_arrays, "json": _save_json,
         "pairs": _save_pairs, "queue": _save_queue, "rngs": _save_rngs, "handle": _save_handle,
         "handles": _save_handles}
_LOAD = {"fleet": _load_fleet, "int": _load_int, "array": _load_array, "arrays": _load_arrays, "json": _load_json,
         "pairs": _load_pairs, "queue": _load_queue, "rngs": _load_rngs, "handle": _load_handle,
         "handles": _load_handles}
