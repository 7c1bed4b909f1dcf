# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The nozzle axis field's FFT Gaussian filter equals scipy's direct one."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from curved_deposition.geometry.axis import gaussian_along


@pytest.mark.parametrize('count, sigma', [(1, 2.0), (50, 100.0), (5000, 100.0), (3000, 3.3)])
def test_fft_filter_matches_direct_filter(count: int, sigma: float) -> None:
    """Same kernel, same held edges: equal to round-off, also on paths shorter than it."""
    values = np.random.default_rng(count).normal(size=(count, 3)).cumsum(axis=0)
    direct = gaussian_filter1d(values, sigma, axis=0, mode='nearest')
    assert np.abs(gaussian_along(values, sigma) - direct).max() < 1e-9 * (1 + np.abs(values).max())
