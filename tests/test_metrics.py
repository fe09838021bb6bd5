"""Performance measures: eq. (rmsee) and the closed-loop measures of section 4.3."""

from __future__ import annotations

import numpy as np
import pytest

from efuzzy.errors import ValidationError
from efuzzy.metrics import energy, input_peaks, rmse, settling_steps


def test_rmse_is_the_mean_euclidean_error_of_eq_rmsee():
    actual = np.array([[3.0, 4.0], [0.0, 0.0], [1.0, 1.0]])
    estimate = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    # per-step errors 5, 0, 1 -> mean 2; a true RMS would be sqrt(26 / 3) = 2.94
    assert rmse(actual, estimate) == pytest.approx(2.0, abs=1e-15)
    assert rmse(actual, estimate) != pytest.approx(np.sqrt(26 / 3))


@pytest.mark.parametrize("actual, estimate", [
    (np.zeros((3, 2)), np.zeros((2, 2))),
    (np.zeros(3), np.zeros(3)),
    (np.zeros((0, 2)), np.zeros((0, 2))),
])
def test_rmse_rejects_mismatched_or_empty_arrays(actual, estimate):
    with pytest.raises(ValidationError, match="actual and estimate"):
        rmse(actual, estimate)


def test_settling_steps_by_hand():
    bands = (0.1, 0.1)
    states = np.array([[1.0, 0.0], [0.05, 0.2], [0.05, 0.05], [0.0, 0.0]])
    assert settling_steps(states, bands) == 2
    assert settling_steps(states[2:], bands) == 0
    assert settling_steps(np.array([[0.0, 0.0], [0.5, 0.0]]), bands) is None
    assert settling_steps(states, 0.1) == 2  # one band for every state


def test_settling_steps_rejects_bad_bands():
    with pytest.raises(ValidationError, match="bands"):
        settling_steps(np.zeros((3, 2)), (0.1, 0.1, 0.1))
    with pytest.raises(ValidationError, match="bands"):
        settling_steps(np.zeros((3, 2)), (0.1, np.nan))


def test_energy_and_input_peaks_by_hand():
    assert energy(np.array([[1.0, 2.0], [0.0, -1.0]])) == pytest.approx(6.0)
    peak, peak_lin = input_peaks(np.array([[3.0], [-4.0]]), np.array([[1.0], [2.0]]))
    assert (peak, peak_lin) == (4.0, 2.0)
