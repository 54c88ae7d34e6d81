"""needleplan.arrays against numpy's own functions."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from needleplan.arrays import sorted_unique


@given(hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=2, max_side=30),
                  elements=st.floats(-1e3, 1e3).map(lambda v: round(v, 1))))
def test_sorted_unique_is_numpys_unique(values: np.ndarray) -> None:
    got = sorted_unique(values)
    assert np.array_equal(got, np.unique(values))
    assert got.dtype == values.dtype


def test_sorted_unique_of_integers_and_of_nothing() -> None:
    assert sorted_unique(np.array([3, 1, 3, 2, 1])).tolist() == [1, 2, 3]
    assert sorted_unique(np.array([], dtype=float)).size == 0
