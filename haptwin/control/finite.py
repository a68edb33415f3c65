"""The loop's finite checks, at a fraction of numpy's per-call cost."""

from __future__ import annotations

import math

import numpy as np


def all_finite(values: np.ndarray) -> bool:
    """``np.isfinite(values).all()``: no NaN or infinity among ``values``.

    For a 1-D array (the loop's (7,) and (3,) vectors) the check runs on plain floats,
    about 0.4 µs instead of 1.5 µs; other shapes go through numpy.
    """
    if values.ndim == 1:
        return all(map(math.isfinite, values.tolist()))
    return bool(np.isfinite(values).all())
