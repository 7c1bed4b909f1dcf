# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Piecewise quintics through timed points: quintic, cubic or linear, as a controller does."""

import numpy as np
import pytest

from curved_deposition.robot.quintic import through_points


def evaluate(coefficients, t: np.ndarray, order: int = 0) -> np.ndarray:
    """Return the values (k, 1) of a polynomial (lowest power first) or of a derivative."""
    return np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(
        coefficients, order))[:, None]


def test_a_quintic_through_positions_velocities_and_accelerations_is_exact():
    rng = np.random.default_rng(4)
    coefficients = rng.normal(size=6)
    knots = np.array([0.0, 0.3, 1.1, 1.5, 2.4])
    spline = through_points(knots, *(evaluate(coefficients, knots, k) for k in range(3)))
    t = np.linspace(-0.5, 2.4, 97).clip(0.0)
    for order in range(4):
        assert spline(t, order) == pytest.approx(evaluate(coefficients, t, order), abs=1e-9)


def test_positions_and_velocities_give_the_cubic_and_positions_alone_straight_lines():
    knots = np.array([0.0, 0.5, 1.25, 2.0])
    cubic = np.array([0.2, -1.0, 0.7, 0.3])
    spline = through_points(knots, evaluate(cubic, knots), evaluate(cubic, knots, 1))
    t = np.linspace(0.0, 2.0, 41)
    assert spline(t) == pytest.approx(evaluate(cubic, t), abs=1e-12)
    lines = through_points(knots, evaluate(cubic, knots))
    inside = t[(t > 0.5) & (t < 1.25)]
    expected = np.interp(inside, knots, evaluate(cubic, knots)[:, 0])
    assert lines(inside)[:, 0] == pytest.approx(expected, abs=1e-12)
    assert np.all(lines(inside, 2) == pytest.approx(0.0, abs=1e-9))


def test_times_must_increase():
    with pytest.raises(ValueError, match='strictly increasing'):
        through_points(np.array([0.0, 1.0, 1.0]), np.zeros((3, 2)))
