"""A per-satellite memo of a row-wise function of states (mean elements of unchanged states).

The engine converts the same inertial states to mean elements several times at one instant: the
policy's view at a check, the recorders' sample at the same time, and the mean-element fast path
starting from there. :class:`RowMemo` keeps, per satellite, the last state it was given and the
result; a satellite whose state is bit-for-bit the same gets the stored row back, the others are
computed in one batch call. The results are therefore exactly those of the function.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class RowMemo:
    """Memo of ``fn(states (n, 6)) -> (n, k)`` per satellite index.

    Examples
    --------
    >>> calls = []
    >>> memo = RowMemo(lambda s: calls.append(len(s)) or s[:, :2] * 2.0, n=3)
    >>> x = np.arange(18.0).reshape(3, 6)
    >>> memo(np.array([0, 2]), x[[0, 2]]).tolist(), memo(np.arange(3), x).tolist()[1], calls
    ([[0.0, 2.0], [24.0, 26.0]], [12.0, 14.0], [2, 1])
    """

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], n: int) -> None:
        self.fn = fn
        self._state = np.full((n, 6), np.nan)
        self._value: np.ndarray | None = None

    def __call__(self, idx: np.ndarray, states: np.ndarray) -> np.ndarray:
        idx = np.asarray(idx, dtype=np.int64)
        states = np.asarray(states, dtype=float)
        hit = np.all(self._state[idx] == states, axis=1) if self._value is not None else np.zeros(idx.size, bool)
        if np.all(hit):
            return self._value[idx].copy()
        miss = ~hit
        new = np.asarray(self.fn(states[miss]), dtype=float)
        if self._value is None:
            self._value = np.full((self._state.shape[0], new.shape[1]), np.nan)
        out = np.empty((idx.size, new.shape[1]))
        out[hit] = self._value[idx[hit]]
        out[miss] = new
        self._state[idx[miss]] = states[miss]
        self._value[idx[miss]] = new
        return out
