"""The one shape convention of the kernels: one row ``(k,)`` or rows ``(n, k)`` in, the same leading shape out.

A kernel takes an element set or a state as ``(6,)`` or ``(n, 6)`` (a position as ``(3,)`` or ``(n, 3)``),
works on rows, and gives back one row for one row: :func:`as_rows` on the way in, :func:`like_input` on
the way out.
"""

from __future__ import annotations

import numpy as np

__all__ = ["as_rows", "like_input"]


def as_rows(x, name: str, width: int = 6, copy: bool = False) -> tuple[np.ndarray, bool]:
    """``x`` as float rows ``(n, width)`` and whether it was one row ``(width,)``.

    ``copy=True`` returns a fresh array (for kernels that write into their rows). Raises ``ValueError`` naming
    ``name`` and the shapes accepted for any other shape.
    """
    arr = np.asarray(x, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != width:
        raise ValueError(f"{name}: expected shape ({width},) or (n, {width}), got {arr.shape}")
    rows = np.atleast_2d(arr)
    return (rows.copy() if copy else rows), arr.ndim == 1


def like_input(out: np.ndarray, single: bool) -> np.ndarray:
    """``out`` (n, ...) as the caller gave its input: the first row when that was one row (``single``)."""
    return out[0] if single else out
