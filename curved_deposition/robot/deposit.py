# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 7c: what the timed trajectory deposits, measured on its 250 Hz samples.

The extruder follows the nozzle: wherever the nozzle slows below the print speed the flow drops
with it, so the bead cross-section stays the same. ``bead_mm`` is the bead laid so far: the
nozzle's own path length (forward kinematics of the samples) while it deposits, scaled to the
planned depositing length (the nozzle rounds corners within the path tolerance, 0.7 % shorter
on the star), so the material total is the plan's. This module also measures the share of the
bead laid at the print speed, the nozzle axis against the layer normal and +Z, and which joint
limit binds where the nozzle is slow.
"""

from dataclasses import dataclass

import numpy as np

from curved_deposition.geometry.axis import axis_deviation_summary, unit
from curved_deposition.geometry.frames import m_to_mm
from curved_deposition.geometry.path import Toolpath
from curved_deposition.robot.model import Robot
from curved_deposition.robot.timing import JointSpline, Limits, local_tool_ratio

SPEED_BAND = 0.05          # "at print speed" means within +-5 % of it
SLOW_SHARE = 0.95          # samples slower than this x the print speed are "slow"
LIMIT_KINDS = ('velocity', 'acceleration', 'jerk')
NEED_PERCENTILE = 95       # the demand figure: this percentile over the slow samples


@dataclass(frozen=True)
class Deposit:
    """Per-sample deposition of a timed trajectory.

    bead_mm : (k,) bead laid by each sample, mm, non-decreasing, from 0
    position : (k,) fractional path point of each sample
    point : (k,) int, the path move (into point + 1) each sample is on
    depositing : (k,) bool, the sample's move deposits
    speed : (k-1,) nozzle speed between consecutive samples, mm/s
    rotations : (k, 3, 3) the samples' nozzle frames, world
    """

    bead_mm: np.ndarray
    position: np.ndarray
    point: np.ndarray
    depositing: np.ndarray
    speed: np.ndarray
    rotations: np.ndarray


def path_point_of(parameter: np.ndarray, knot_u: np.ndarray, first: np.ndarray,
                  last: np.ndarray) -> np.ndarray:
    """Fractional path point index (k,) of each sample parameter u (k,), mm.

    knot_u : (m,) knot parameters; first, last : (m-1,) path points at or before and at or
    after each knot segment (``Knots.spans``)
    """
    segment = np.clip(np.searchsorted(knot_u, parameter, side='right') - 1, 0, len(first) - 1)
    span = knot_u[segment + 1] - knot_u[segment]
    fraction = np.clip((parameter - knot_u[segment]) / span, 0.0, 1.0)
    return first[segment] + fraction * (last[segment] - first[segment])


def deposit(toolpath: Toolpath, rotations: np.ndarray, tips_m: np.ndarray, position: np.ndarray,
            rate: float) -> Deposit:
    """Bead per sample from nozzle frames (k, 3, 3) and tips (k, 3) m, world, at ``rate`` Hz.

    position : (k,) fractional path point of each sample (:func:`path_point_of`)
    """
    n = len(toolpath.points)
    point = np.clip(np.floor(position).astype(int), 0, n - 2)
    depositing = toolpath.extrude[point + 1]
    steps = m_to_mm(np.linalg.norm(np.diff(tips_m, axis=0), axis=1))
    laid = steps * depositing[:-1]
    total = float(laid.sum())
    scale = toolpath.length_mm / total if total > 0.0 else 0.0
    bead = np.concatenate([[0.0], np.cumsum(laid * scale)])
    return Deposit(bead_mm=bead, position=position, point=point, depositing=depositing,
                   speed=steps * rate, rotations=rotations)


def speed_figures(result: Deposit, duration: float, print_speed: float) -> dict:
    """Bead rate, mean nozzle speed and the share of the bead laid within SPEED_BAND."""
    laid = np.diff(result.bead_mm)
    near = np.abs(result.speed / print_speed - 1.0) <= SPEED_BAND
    bead = float(result.bead_mm[-1])
    return {
        'bead_mm': bead,
        'bead_rate_mm_s': bead / duration if duration > 0 else 0.0,
        'print_speed_ratio': bead / duration / print_speed if duration > 0 else 0.0,
        'mean_tool_speed_mm_s': float(result.speed.mean()) if len(result.speed) else 0.0,
        'bead_share_at_print_speed': float(laid[near].sum() / bead) if bead > 0 else 0.0,
    }


def axis_figures(toolpath: Toolpath, axes_part: np.ndarray, position: np.ndarray) -> dict:
    """Sample nozzle axes (k, 3), part frame, against the layer normal and +Z, deg.

    position : (k,) fractional path point of each sample; its normal is interpolated between
    the two path points around it
    """
    figures = axis_deviation_summary(axes_part, between_points(toolpath.layer_normals, position))
    tilt = np.degrees(np.arccos(np.clip(axes_part[:, 2], -1.0, 1.0)))
    return {**figures, 'max_axis_tilt_deg': float(tilt.max(initial=0.0))}


def between_points(vectors: np.ndarray, position: np.ndarray) -> np.ndarray:
    """Return unit vectors (k, 3) at fractional path points (k,), linear between points' (n, 3)."""
    point = np.clip(np.floor(position).astype(int), 0, len(vectors) - 2)
    fraction = (position - point)[:, None]
    return unit((1.0 - fraction) * vectors[point] + fraction * vectors[point + 1])


def binding_limit(positions: np.ndarray, rate: float, limits: Limits, joint_names: tuple,
                  slow: np.ndarray, layer: np.ndarray) -> dict:
    """Name the joint limit closest to binding where the nozzle is slow, and where.

    slow : (k-1,) bool, slow sample intervals; layer : (k,) layer of each sample. Returns the
    slow time, the (limit, joint) nearest its limit for the largest share of it, that share,
    and the layers holding most of the slow time.
    """
    if not slow.any():
        return {'slow_time_s': 0.0}
    k = len(positions)
    ratios = np.zeros((len(LIMIT_KINDS), k, positions.shape[1]))
    for order, limit in enumerate((limits.velocity, limits.acceleration, limits.jerk), start=1):
        diff = np.abs(np.diff(positions, n=order, axis=0)) * rate ** order / limit
        ratios[order - 1, order:order + len(diff)] = diff   # each ends at its sample
    rows = np.flatnonzero(slow) + 1
    flat = ratios[:, rows].transpose(1, 0, 2).reshape(len(rows), -1).argmax(axis=1)
    counts = np.bincount(flat, minlength=ratios.shape[0] * ratios.shape[2])
    best = int(counts.argmax())
    kind, joint = divmod(best, positions.shape[1])
    layers, per_layer = np.unique(layer[rows], return_counts=True)
    top = layers[np.argsort(-per_layer, kind='stable')][:3]
    return {'slow_time_s': float(len(rows) / rate), 'limit': LIMIT_KINDS[kind],
            'joint': joint_names[joint], 'share_of_slow_time': float(counts[best] / len(rows)),
            'layers': [int(v) for v in top]}


def demand_at_print_speed(binding: dict, spline: JointSpline, parameter: np.ndarray,
                          slow: np.ndarray, limits: Limits, joint_names: tuple,
                          print_speed: float) -> dict:
    """Return what the binding joint needs to keep the print speed where the nozzle is slow.

    At du/dt = print speed / (tool mm per mm of u) the joint's velocity, acceleration or jerk
    along the spline is |dq/du| du/dt, |d2q/du2| du/dt^2 or |d3q/du3| du/dt^3 (the terms of a
    changing du/dt left out). Returns its NEED_PERCENTILE over the slow samples (k-1,), the
    limit and their ratio: above 1 the print speed is out of that joint's reach there.
    """
    if 'limit' not in binding:
        return {}
    order = LIMIT_KINDS.index(binding['limit']) + 1
    joint = joint_names.index(binding['joint'])
    u = parameter[np.flatnonzero(slow) + 1]
    segment = spline.segment_of(u)
    rate = print_speed / local_tool_ratio(spline, u, segment)
    need = np.abs(spline(u, order)[:, joint]) * rate ** order
    value = float(np.percentile(need, NEED_PERCENTILE))
    limit = float((limits.velocity, limits.acceleration, limits.jerk)[order - 1][joint])
    return {'needed_at_print_speed': value, 'limit_value': limit,
            'needed_over_limit': value / limit}


def point_times(toolpath: Toolpath, position: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Time (n,) s at which the nozzle passes each path point, from the samples' positions."""
    rising = np.concatenate([[True], np.diff(position) > 0.0])
    return np.interp(np.arange(len(toolpath.points)), position[rising], times[rising])


def part_axes(robot: Robot, rotations: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Nozzle axes (k, 3) of world nozzle rotations (k, 3, 3), in the part frame, unit."""
    _, axes = robot.world_to_base(np.zeros((len(rotations), 3)), -rotations[:, :, 2])
    axes = axes @ pose[:3, :3]
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)
