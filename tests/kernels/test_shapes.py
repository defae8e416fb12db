"""The kernels' shape convention (:mod:`sim.kernels.shapes`): one row in, one row out; rows in, rows out."""

from __future__ import annotations

import numpy as np
import pytest

from sim.kernels.shapes import as_rows, like_input


def test_one_row_and_rows_round_trip():
    rows, single = as_rows([1, 2, 3, 4, 5, 6], "x")
    assert rows.shape == (1, 6) and rows.dtype == float and single
    assert like_input(rows, single).shape == (6,)
    many, single = as_rows(np.zeros((4, 3)), "r_m", 3)
    assert many.shape == (4, 3) and not single
    assert like_input(many, single) is many


def test_copy_is_a_fresh_array():
    x = np.zeros((2, 6))
    assert as_rows(x, "x")[0] is x
    fresh, _ = as_rows(x, "x", copy=True)
    fresh[0, 0] = 1.0
    assert x[0, 0] == 0.0


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((2, 7)), np.zeros((2, 2, 6)), np.float64(1.0)])
def test_other_shapes_are_refused_by_name(bad):
    with pytest.raises(ValueError, match=r"mean_nonsingular: expected shape \(6,\) or \(n, 6\)"):
        as_rows(bad, "mean_nonsingular")
