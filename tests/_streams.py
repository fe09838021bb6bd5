"""Data streams shared by the tests."""

import numpy as np


def henon(steps: int, x0=(1.0, 0.0)) -> np.ndarray:
    """``steps + 1`` states of the uncontrolled Henon map (eq. (hen1)) from ``x0``."""
    x = np.empty((steps + 1, 2))
    x[0] = x0
    for k in range(steps):
        x[k + 1] = (x[k, 1] + 1.0 - 1.4 * x[k, 0] * x[k, 0], 0.3 * x[k, 0])
    return x
