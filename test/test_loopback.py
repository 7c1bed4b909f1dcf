# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Loopback sampling of timed trajectories and point-to-polyline tracking distances."""

import numpy as np
import pytest

from curved_deposition.ros.loopback import depositing_span, Polyline, TrajectorySampler


def test_sampler_is_exact_for_cubics_and_hits_the_knots():
    times = np.array([0.0, 0.4, 1.0, 1.5, 2.5])
    q = np.column_stack([times**3 - 2 * times, 0.5 * times**2])
    v = np.column_stack([3 * times**2 - 2, times])
    sampler = TrajectorySampler(times, q, v)
    assert sampler.duration == 2.5
    for t in np.linspace(0.0, 2.5, 37):
        position, velocity = sampler.sample(t)
        assert position == pytest.approx([t**3 - 2 * t, 0.5 * t**2], abs=1e-12)
        assert velocity == pytest.approx([3 * t**2 - 2, t], abs=1e-12)
    assert sampler.sample(-1.0)[0] == pytest.approx(q[0])
    assert sampler.sample(9.0)[0] == pytest.approx(q[-1])


def test_sampler_knots_between():
    sampler = TrajectorySampler(np.arange(5.0), np.zeros((5, 1)), np.zeros((5, 1)))
    assert sampler.knots_between(0.5, 3.0).tolist() == [1, 2, 3]
    assert sampler.knots_between(-1.0, 0.0).tolist() == [0]


def test_sampler_refuses_decreasing_times():
    with pytest.raises(ValueError, match='must not decrease'):
        TrajectorySampler(np.array([0.0, 1.0, 0.5]), np.zeros((3, 2)), np.zeros((3, 2)))


def test_polyline_distances_measure_to_segments_not_vertices():
    polyline = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]])
    points = np.array([[5.0, 1.0, 0.0],     # above the middle of the first segment
                       [5.0, 0.0, -2.0],
                       [12.0, 5.0, 0.0],    # beside the second segment
                       [-3.0, 4.0, 0.0]])   # beyond the start
    assert Polyline(polyline).distances(points) == pytest.approx([1.0, 2.0, 2.0, 5.0])


def test_polyline_distances_match_brute_force_on_a_helix():
    t = np.linspace(0, 6 * np.pi, 400)
    polyline = np.column_stack([np.cos(t), np.sin(t), 0.05 * t])
    points = polyline[:-1] + 0.5 * np.diff(polyline, axis=0) + \
        np.random.default_rng(3).normal(scale=0.01, size=(399, 3))
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    s = np.clip(np.einsum('nmk,mk->nm', points[:, None] - a[None], ab) / (ab * ab).sum(1), 0, 1)
    brute = np.linalg.norm(points[:, None] - (a[None] + s[..., None] * ab[None]), axis=2).min(1)
    assert Polyline(polyline).distances(points) == pytest.approx(brute, abs=1e-12)


def test_a_long_segment_is_not_hidden_by_a_cluster_of_nearer_vertices():
    # a dense cluster of vertices 0.2 away and one long segment passing 0.05 away
    cluster = np.column_stack([np.linspace(0.0, 0.01, 20), np.full(20, 0.2), np.zeros(20)])
    polyline = np.vstack([cluster, [[-1.0, -0.05, 0.0], [1.0, -0.05, 0.0]]])
    point = np.zeros((1, 3))
    assert Polyline(polyline).distances(point)[0] == pytest.approx(0.05, abs=1e-9)


def test_polyline_of_one_vertex_and_no_points():
    single = Polyline(np.array([[1.0, 2.0, 2.0]]))
    assert single.distances(np.zeros((1, 3))) == pytest.approx([3.0])
    assert Polyline(np.eye(3)).distances(np.zeros((0, 3))).shape == (0,)


def test_depositing_span_runs_from_the_first_bead_to_the_last():
    times = np.arange(8) * 0.5
    bead = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 2.5, 2.5, 2.5])  # approach, path, retreat
    assert depositing_span(times, bead) == (1.0, 2.5)
    assert depositing_span(times, np.zeros(8)) == (-np.inf, np.inf)   # no bead: track it all
