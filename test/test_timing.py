# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Timing: C2 joint spline, speed caps from its derivative bounds, ruckig zones, limit checks."""

import numpy as np
import pytest
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory

from curved_deposition.robot.timing import (
    derivative_bounds, finite_difference_check, joint_spline, Limits, reachable_speed,
    time_spline)

LIMITS = Limits(lower=np.full(3, -3.0), upper=np.full(3, 3.0), velocity=np.array([1.0, 1.0, 2.0]),
                acceleration=np.array([2.0, 2.0, 4.0]), jerk=np.array([20.0, 20.0, 40.0]))


def wavy_knots(count: int = 400, step_mm: float = 0.4):
    """Knots (count, 3) of a smooth joint path with one sharp corner, tool steps (count-1,)."""
    s = np.arange(count) * step_mm
    q = np.column_stack([0.002 * s, 0.3 * np.sin(s / 15.0), 0.1 * np.cos(s / 7.0)])
    q[count // 2:, 0] += 0.01 * np.arange(count - count // 2) * step_mm   # kink in joint 0
    return q, np.full(count - 1, step_mm)


@pytest.fixture(scope='module')
def timed():
    """Return the spline of the wavy knots and its timing at 250 Hz, print speed 20 mm/s."""
    q, steps = wavy_knots()
    spline = joint_spline(q, steps, LIMITS, 20.0)
    return q, spline, time_spline(spline, LIMITS, 20.0, 250.0, 0.95)


def test_spline_passes_the_knots_and_is_c2(timed):
    q, spline, _ = timed
    np.testing.assert_allclose(spline(spline.u), q, atol=1e-12)
    inner = spline.u[1:-1]
    for order in (0, 1, 2):
        before = spline(inner - 1e-9, order)
        after = spline(inner + 1e-9, order)
        scale = np.abs(spline(spline.u, order)).max() + 1e-12
        assert np.abs(before - after).max() < 1e-5 * scale + 1e-6


def test_derivative_bounds_hold_on_dense_samples(timed):
    _, spline, _ = timed
    d1, d2, d3 = derivative_bounds(spline)
    fractions = np.linspace(0.0, 1.0 - 1e-9, 11)     # the third derivative jumps at knots
    u = (spline.u[:-1, None] + np.diff(spline.u)[:, None] * fractions).ravel()
    segment = np.repeat(np.arange(len(d1)), len(fractions))
    for order, bound in ((1, d1), (2, d2), (3, d3)):
        values = np.abs(spline(np.minimum(u, spline.u[-1] - 1e-12), order))
        assert np.all(values <= bound[segment] * (1 + 1e-9) + 1e-12)


def test_trajectory_respects_limits_and_rests_at_both_ends(timed):
    q, spline, timing = timed
    dt = np.diff(timing.times)
    np.testing.assert_allclose(dt, 1 / 250.0, rtol=1e-9)
    report = finite_difference_check(timing.times, timing.positions, LIMITS)
    assert report['ok'], report
    assert report['jerk'] > 0.5                  # the caps are used, not just respected
    for name in ('velocities', 'accelerations'):
        np.testing.assert_allclose(getattr(timing, name)[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(timing.positions[[0, -1]], q[[0, -1]], atol=1e-12)
    assert np.all(np.diff(timing.parameter) >= 0.0)   # forwards along the path only


def test_sampled_velocities_match_the_positions(timed):
    _, _, timing = timed
    central = (timing.positions[2:] - timing.positions[:-2]) * 125.0
    scale = np.abs(timing.velocities).max()
    assert np.abs(central - timing.velocities[1:-1]).max() < 0.02 * scale


def test_tool_runs_at_print_speed_where_the_limits_allow():
    q = np.column_stack([np.linspace(0.0, 0.2, 500), np.zeros(500), np.zeros(500)])
    steps = np.full(499, 0.4)                            # 200 mm straight, gentle joints
    spline = joint_spline(q, steps, LIMITS, 20.0)
    timing = time_spline(spline, LIMITS, 20.0, 250.0, 0.95)
    tool = np.gradient(timing.parameter, timing.times) * spline.tool_ratio[0]
    assert abs(np.median(tool) - 20.0) < 0.05
    assert 10.0 < timing.duration < 10.5                 # 200 mm at 20 mm/s plus the ramps


def test_reachable_speed_matches_ruckig():
    for v0, v1, accel, jerk in ((0.0, 5.0, 10.0, 100.0), (2.0, 30.0, 50.0, 200.0),
                                (1.0, 1.5, 100.0, 10.0)):
        inp = InputParameter(1)
        inp.control_interface = ControlInterface.Velocity
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [v0], [0.0]
        inp.target_velocity, inp.target_acceleration = [v1], [0.0]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [100.0], [accel], [jerk]
        trajectory = Trajectory(1)
        assert Ruckig(1).calculate(inp, trajectory) == Result.Working
        distance = trajectory.at_time(trajectory.duration)[0][0]
        assert reachable_speed(v0, distance, accel, jerk) == pytest.approx(v1, rel=1e-6)


def test_finite_difference_check_flags_each_violation():
    times = np.arange(100) / 250.0
    fast = np.column_stack([2.5 * times, np.zeros(100), np.zeros(100)])   # 2.5 rad/s > 1
    report = finite_difference_check(times, fast, LIMITS)
    assert not report['ok'] and report['velocity'] == pytest.approx(2.5)
    outside = np.full((100, 3), 3.5)
    assert finite_difference_check(times, outside, LIMITS)['position_excess'] == \
        pytest.approx(0.5)
    jerky = np.zeros((100, 3))
    jerky[50:, 2] = 1e-4                                                # a step: huge jerk
    assert finite_difference_check(times, jerky, LIMITS)['jerk'] > 1.0


def test_repeated_knots_are_refused():
    q = np.zeros((3, 3))
    with pytest.raises(ValueError, match='remove repeated points'):
        joint_spline(q, np.zeros(2), LIMITS, 20.0)
