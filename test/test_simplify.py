# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Walk thinning keeps every dropped sample within the chord tolerance and moves short."""

import numpy as np
import pytest

from curved_deposition.geometry.meshtools import segment_distances, simplify_polyline

TOLERANCE, MAX_STEP = 0.01, 0.38


def _random_walk(seed: int) -> np.ndarray:
    """Return a 3D polyline sampled every 0.1 mm: arcs of random radii, kinks and straights."""
    rng = np.random.default_rng(seed)
    turns = np.concatenate([np.full(rng.integers(5, 200), rng.choice([0.0, 1.0 / r]))
                            for r in rng.uniform(0.3, 30.0, size=20)])
    turns[rng.integers(0, len(turns), size=5)] = rng.uniform(0.5, 2.0, size=5) / 0.1  # kinks
    heading = np.cumsum(turns * 0.1)
    flat = np.cumsum(0.1 * np.column_stack([np.cos(heading), np.sin(heading)]), axis=0)
    return np.column_stack([flat, 0.2 * np.sin(flat[:, 0] / 3.0)])


@pytest.mark.parametrize('seed', range(8))
def test_thinned_walk_stays_within_tolerance(seed: int) -> None:
    """Dropped points lie within tolerance of their chord; kept moves stay under max_step."""
    points = _random_walk(seed)
    fixed = np.random.default_rng(seed).random(len(points)) < 0.01
    kept = simplify_polyline(points, TOLERANCE, MAX_STEP, fixed)
    assert kept[0] == 0 and kept[-1] == len(points) - 1
    assert np.all(np.diff(kept) > 0)
    assert set(np.flatnonzero(fixed)) <= set(kept)
    chord = np.searchsorted(kept, np.arange(len(points)), side='right') - 1
    inner = np.setdiff1d(np.arange(len(points)), kept)
    stray = segment_distances(points[inner], points[kept[chord[inner]]],
                              points[kept[chord[inner] + 1]])
    assert stray.max(initial=0.0) <= TOLERANCE + 1e-12
    assert np.linalg.norm(np.diff(points[kept], axis=0), axis=1).max() <= MAX_STEP + 1e-12
    assert len(kept) < 0.6 * len(points)   # it does thin: 0.1 mm samples, 0.38 mm moves
