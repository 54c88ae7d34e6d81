"""Small array helpers shared by several modules."""

from __future__ import annotations

import numpy as np


def sorted_unique(values: np.ndarray) -> np.ndarray:
    """The distinct values of ``values``, flattened and sorted ascending, shape (k,).

    The same as ``np.unique(values)`` for finite values, without its first call's import of
    ``numpy.ma`` (several milliseconds on every CLI start).
    """
    a = np.sort(np.asarray(values).ravel())
    if a.size < 2:
        return a
    keep = np.empty(a.size, dtype=bool)
    keep[0] = True
    np.not_equal(a[1:], a[:-1], out=keep[1:])
    return a[keep]
