# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The least-acceleration axis field: inside the cone, smoother than the Gaussian, flat = +Z."""

import numpy as np
import pytest

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.axis import (
    CONE_MARGIN_DEG, deviation_deg, smooth_axes, unit, Z)
from curved_deposition.geometry.axis_fit import least_acceleration_axes
from curved_deposition.pipeline import plan_mesh

STEP_MM = 0.1            # the fields are compared resampled at this arc length
SPEED_MM_S = 20.0


@pytest.fixture(scope='module')
def sharp_part():
    """Plan a generated 6 mm icosahedron: sharp edges, curved top layers."""
    config = PlannerConfig.load()
    return plan_mesh(parts.icosahedron(6.0, 0.3), config).toolpath, config


def angular_acceleration(points: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Return |a''| v^2 (k,), rad/s^2 at the print speed, of the axes resampled along the path."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    s = np.arange(0.0, arc[-1], STEP_MM)
    resampled = unit(np.column_stack([np.interp(s, arc, axes[:, k]) for k in range(3)]))
    return np.linalg.norm(np.diff(resampled, 2, axis=0), axis=1) / STEP_MM ** 2 * SPEED_MM_S ** 2


def test_the_field_stays_in_the_cone_and_turns_slower_than_the_gaussian(sharp_part):
    """Within the cone and tilt (less the margin); RMS and p99 |a''| well below the filter's."""
    toolpath, config = sharp_part
    normals = toolpath.normals
    fitted = least_acceleration_axes(toolpath.points, normals, np.zeros(len(normals), bool),
                                     config.axis_tolerance_deg, config.max_tilt_deg)
    gaussian = smooth_axes(toolpath.points, normals, config.axis_smoothing_mm,
                           config.axis_tolerance_deg, config.max_tilt_deg)
    assert deviation_deg(fitted, normals).max() <= config.axis_tolerance_deg - CONE_MARGIN_DEG \
        + 1e-6
    assert deviation_deg(fitted, np.broadcast_to(Z, fitted.shape)).max() <= \
        config.max_tilt_deg - CONE_MARGIN_DEG + 1e-6
    new = angular_acceleration(toolpath.points, fitted)
    old = angular_acceleration(toolpath.points, gaussian)
    assert np.sqrt(np.mean(new ** 2)) < 0.5 * np.sqrt(np.mean(old ** 2))
    assert np.percentile(new, 99) < 0.5 * np.percentile(old, 99)


def test_the_planned_path_keeps_flat_layers_exactly_vertical(sharp_part):
    """Every layer whose normals are all +Z has axes exactly +Z; the curved ones lean."""
    toolpath, config = sharp_part
    flat = [k for k in np.unique(toolpath.layer)
            if np.all(toolpath.normals[toolpath.layer == k] == Z)]
    assert flat, 'the icosahedron has flat layers below its curved top'
    on_flat = np.isin(toolpath.layer, flat)
    assert np.all(toolpath.axes[on_flat] == Z)
    assert deviation_deg(toolpath.axes[~on_flat], np.broadcast_to(Z, (int((~on_flat).sum()),
                                                                      3))).max() > 1.0
    assert deviation_deg(toolpath.axes, toolpath.normals).max() <= config.axis_tolerance_deg


def test_a_constant_axis_where_every_cone_holds_one():
    """Normals scattered within 10 deg of one direction, cone 15 deg: one axis throughout."""
    rng = np.random.default_rng(3)
    centre = unit(np.array([[0.2, 0.1, 1.0]]))[0]
    normals = unit(centre + 0.08 * rng.normal(size=(400, 3)))
    normals = normals[deviation_deg(normals, np.broadcast_to(centre, normals.shape)) < 10.0]
    points = np.column_stack([np.linspace(0.0, 40.0, len(normals)), np.zeros((len(normals), 2))])
    axes = least_acceleration_axes(points, normals, np.zeros(len(normals), bool), 15.0 + 2.0 *
                                   CONE_MARGIN_DEG, 60.0)
    assert deviation_deg(axes, np.broadcast_to(axes[0], axes.shape)).max() < 0.5
