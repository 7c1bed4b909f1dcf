# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Frames and units without ROS: nozzle-axis quaternions, part placement, layer colours."""

import numpy as np
import pytest

from curved_deposition.geometry import frames


def random_axes(n: int, seed: int = 1) -> np.ndarray:
    """Return n random unit vectors, some straight up and one straight down."""
    axes = np.random.default_rng(seed).normal(size=(n, 3))
    axes[0] = [0, 0, 1]
    axes[1] = [0, 0, -1]
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


def test_axis_quaternions_put_the_z_axis_on_the_nozzle_axis():
    axes = random_axes(200)
    q = frames.axis_quaternions(axes)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    assert np.allclose(frames.quaternion_z_axes(q), axes, atol=1e-12)


def test_part_points_in_base_converts_mm_and_applies_the_pose():
    pose = np.eye(4)
    pose[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    pose[:3, 3] = [0.4, 0.1, 0.05]
    points = frames.part_points_in_base(np.array([[10.0, 20.0, 5.0]]), pose)
    assert np.allclose(points, [[0.38, 0.11, 0.055]])
    assert np.allclose(frames.part_axes_in_base(np.array([[1.0, 0, 0]]), pose), [[0, 1, 0]])


def test_zero_quaternion_is_refused():
    with pytest.raises(ValueError, match='zero quaternion'):
        frames.quaternion_matrix(0.0, 0.0, 0.0, 0.0)


def test_layer_colours_run_from_blue_to_red():
    assert frames.layer_colour(0, 5) == pytest.approx((0.0, 0.0, 1.0, 1.0))
    assert frames.layer_colour(4, 5) == pytest.approx((1.0, 0.0, 0.0, 1.0))
    assert frames.layer_colour(0, 1) == pytest.approx((0.0, 0.0, 1.0, 1.0))
