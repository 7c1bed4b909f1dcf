# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Timing: C2 joint spline, TOPP-RA, the FIR and ruckig jerk passes, repairs, limit checks."""

import numpy as np
import pytest

from curved_deposition.errors import PlanError
from curved_deposition.robot.registry import load_robot
from curved_deposition.robot.timing import (
    filter_width, finite_difference_check, first_speeds, initial_caps, joint_spline, Limits,
    moving_average, ruckig_profile, sample_profile, time_spline, timing_grid, toppra_speeds,
    usage)

LIMITS = Limits(lower=np.full(3, -3.0), upper=np.full(3, 3.0), velocity=np.array([1.0, 1.0, 2.0]),
                acceleration=np.array([2.0, 2.0, 4.0]), jerk=np.array([20.0, 20.0, 40.0]))


def wavy_knots(count: int = 400, step_mm: float = 0.4, kink: bool = True):
    """Knots (count, 3) of a smooth joint path with one sharp corner, tool steps (count-1,)."""
    s = np.arange(count) * step_mm
    q = np.column_stack([0.002 * s, 0.3 * np.sin(s / 15.0), 0.1 * np.cos(s / 7.0)])
    if kink:
        q[count // 2:, 0] += 0.01 * np.arange(count - count // 2) * step_mm   # in joint 0
    return q, np.full(count - 1, step_mm)


@pytest.fixture(scope='module')
def timed():
    """Return the spline of the wavy knots and its timing at 250 Hz, print speed 20 mm/s."""
    q, steps = wavy_knots()
    spline = joint_spline(q, steps, LIMITS, 20.0)
    return q, spline, time_spline(spline, LIMITS, 20.0, 250.0, 0.95, 'fir')


def test_spline_passes_the_knots_and_is_c2(timed):
    q, spline, _ = timed
    np.testing.assert_allclose(spline(spline.u), q, atol=1e-12)
    inner = spline.u[1:-1]
    for order in (0, 1, 2):
        before = spline(inner - 1e-9, order)
        after = spline(inner + 1e-9, order)
        scale = np.abs(spline(spline.u, order)).max() + 1e-12
        assert np.abs(before - after).max() < 1e-5 * scale + 1e-6


def test_trajectory_respects_limits_and_rests_at_both_ends(timed):
    q, spline, timing = timed
    dt = np.diff(timing.times)
    np.testing.assert_allclose(dt, 1 / 250.0, rtol=1e-9)
    report = finite_difference_check(timing.times, timing.positions, LIMITS)
    assert report['ok'], report
    tool = np.gradient(timing.parameter, timing.times) * \
        spline.tool_ratio[spline.segment_of(timing.parameter)]
    assert abs(np.median(tool) - 20.0) < 0.1     # at print speed away from the kink
    for name in ('velocities', 'accelerations'):
        np.testing.assert_allclose(getattr(timing, name)[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(timing.positions[[0, -1]], q[[0, -1]], atol=1e-12)
    assert np.all(np.diff(timing.parameter) >= 0.0)   # forwards along the path only


def test_sampled_velocities_match_the_positions(timed):
    _, _, timing = timed
    central = (timing.positions[2:] - timing.positions[:-2]) * 125.0
    scale = np.abs(timing.velocities).max()
    assert np.abs(central - timing.velocities[1:-1]).max() < 0.02 * scale


def test_timing_reports_progress_between_its_passes():
    """TOPP-RA and every jerk pass report progress, so a cancelled goal stops between them."""
    q, steps = wavy_knots()
    told = []
    time_spline(joint_spline(q, steps, LIMITS, 20.0), LIMITS, 20.0, 250.0, 0.95, 'fir',
                told.append)
    assert len(told) >= 2 and told[0] == 0.5
    assert all(0.0 < a < b <= 1.0 for a, b in zip(told, told[1:]))


def test_tool_runs_at_print_speed_where_the_limits_allow():
    q = np.column_stack([np.linspace(0.0, 0.2, 500), np.zeros(500), np.zeros(500)])
    steps = np.full(499, 0.4)                            # 200 mm straight, gentle joints
    spline = joint_spline(q, steps, LIMITS, 20.0)
    timing = time_spline(spline, LIMITS, 20.0, 250.0, 0.95, 'fir')
    tool = np.gradient(timing.parameter, timing.times) * spline.tool_ratio[0]
    assert abs(np.median(tool) - 20.0) < 0.05
    assert 10.0 < timing.duration < 10.5                 # 200 mm at 20 mm/s plus the ramps


def test_jerk_pass_bounds_the_jerk_toppra_alone_breaks(timed):
    _, spline, timing = timed
    grid = timing_grid(spline)
    caps = initial_caps(spline, grid, LIMITS, 20.0)
    speeds = toppra_speeds(spline, grid, caps, LIMITS, 20.0, 0.95)
    bang_bang = sample_profile(grid, speeds, 250.0)
    raw = usage(spline(bang_bang), 250.0, LIMITS)
    assert raw[1].max() < 1.2 and raw[2].max() > 1.5     # TOPP-RA: accelerations that jump
    filtered = moving_average(bang_bang, filter_width(LIMITS, 250.0))
    assert len(filtered) == len(bang_bang) + filter_width(LIMITS, 250.0) + 1   # adds T only
    final = usage(timing.positions, 250.0, LIMITS)
    assert max(r.max() for r in final) <= 1.0
    assert timing.duration < 1.3 * len(bang_bang) / 250.0   # within 30 % of TOPP-RA's time


def test_moving_average_starts_and_ends_at_rest():
    u = np.concatenate([np.zeros(5), np.linspace(0.0, 10.0, 50), np.full(5, 10.0)])
    out = moving_average(u, 9)
    assert out[0] == 0.0 and out[-1] == 10.0
    assert np.all(np.diff(out) >= -1e-12)
    assert abs(np.diff(out, 3)).max() <= 2 * abs(np.diff(u, 2)).max() / 9 + 1e-12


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
    with pytest.raises(PlanError, match='remove repeated path points'):
        joint_spline(q, np.zeros(2), LIMITS, 20.0)


def test_ruckig_pass_stays_within_the_limits_and_ends_at_rest():
    q, steps = wavy_knots(kink=False)      # at the kink ruckig's pass needs 3.9 x the FIR's time
    spline = joint_spline(q, steps, LIMITS, 20.0)
    fir = time_spline(spline, LIMITS, 20.0, 250.0, 0.95, 'fir')
    timing = time_spline(spline, LIMITS, 20.0, 250.0, 0.95, 'ruckig')
    report = finite_difference_check(timing.times, timing.positions, LIMITS)
    assert report['ok'] and report['jerk'] <= 1.0, report
    for name in ('velocities', 'accelerations'):
        np.testing.assert_allclose(getattr(timing, name)[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(timing.positions[[0, -1]], q[[0, -1]], atol=1e-9)
    assert np.all(np.diff(timing.parameter) >= -1e-12)   # ruckig keeps du/dt >= 0
    assert np.diff(timing.parameter[-3:]).max() * 250.0 < 0.02   # mm/s: at rest at the end
    assert fir.duration < timing.duration < 1.25 * fir.duration


def test_ruckig_profile_never_outruns_toppra():
    q = np.column_stack([np.linspace(0.0, 0.2, 500), np.zeros(500), np.zeros(500)])
    spline = joint_spline(q, np.full(499, 0.4), LIMITS, 20.0)
    grid = timing_grid(spline)
    speeds = toppra_speeds(spline, grid, initial_caps(spline, grid, LIMITS, 20.0), LIMITS,
                           20.0, 0.95)
    u = ruckig_profile(spline, grid, speeds, 250.0, LIMITS)
    assert u[0] == grid[0] and u[-1] == grid[-1]
    assert np.diff(u).max() * 250.0 <= speeds.max() * (1 + 1e-6)
    assert len(u) / 250.0 < 1.05 * len(sample_profile(grid, speeds, 250.0)) / 250.0 + 0.2


def test_an_unknown_jerk_method_is_one_clear_error():
    with pytest.raises(PlanError, match="jerk_method 'rukig' is not one of fir, ruckig"):
        load_robot('ur5', timing_jerk_method='rukig')


def test_first_pass_around_the_binding_caps_equals_toppra_on_the_whole_path(timed):
    """Windows around the kink and the ends give TOPP-RA's speeds; the rest runs at the cap."""
    _, spline, _ = timed
    grid = timing_grid(spline)
    caps = initial_caps(spline, grid, LIMITS, 20.0)
    whole = toppra_speeds(spline, grid, caps, LIMITS, 20.0, 0.95)
    windowed = first_speeds(spline, grid, caps, LIMITS, 20.0, 0.95)
    np.testing.assert_allclose(windowed, whole, rtol=1e-6, atol=1e-6 * whole.max())
    assert np.mean(np.isclose(whole, caps, rtol=1e-3)) > 0.3      # the caps bind there
