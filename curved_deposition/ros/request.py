# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""One planning request of the ROS planner node, checked and run without rclpy.

The node turns service and action requests into :class:`PlanRequest`, calls :func:`run_request`
and turns the :class:`PlanOutcome` (or the PlanError raised) into a reply.
"""

from dataclasses import dataclass
import logging
from pathlib import Path
import re
import time
from typing import Callable, Optional, Sequence

import numpy as np

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanError
from curved_deposition.outputs.plan_folder import write_plan_folder, write_summary
from curved_deposition.pipeline import Plan, plan_file
from curved_deposition.robot.joints import JointPlan, plan_joints
from curved_deposition.robot.model import robot_config_path

LOG = logging.getLogger(__name__)
ROBOT_NAME = re.compile(r'^[a-z][a-z0-9_]*$')


@dataclass(frozen=True)
class PlanRequest:
    """What a client asked for.

    stl_path : part file, absolute
    robot : robot name (config/<robot>.yaml)
    layer_height_mm, spacing_mm : > 0 overrides the node's parameter, else ignored
    part_pose : (4, 4) float, part frame in the robot base frame (m), or None for the robot's
        default placement
    """

    stl_path: str
    robot: str
    layer_height_mm: float = 0.0
    spacing_mm: float = 0.0
    part_pose: Optional[np.ndarray] = None


@dataclass(frozen=True)
class PlanOutcome:
    """A finished plan: the core's Plan and JointPlan and where the files went."""

    plan: Plan
    joints: JointPlan
    output_directory: Path
    planning_time_s: float


def check_part_file(stl_path: str, allowed_directories: Sequence[str]) -> Path:
    """Return the resolved part path, or raise PlanError if it may not be read.

    The path must be absolute and lie, after resolving links, inside one of
    allowed_directories. Existence, size and format are checked when the mesh is loaded.
    """
    if not stl_path:
        raise PlanError('stl_path is empty: give the absolute path of an STL file')
    path = Path(stl_path).expanduser()
    if not path.is_absolute():
        raise PlanError(f'stl_path must be absolute, got {stl_path!r}')
    roots = [Path(d).expanduser().resolve() for d in allowed_directories if d]
    if not roots:
        raise PlanError('no allowed_directories are configured: set the planner parameter '
                        'allowed_directories to the folders parts may be read from')
    resolved = path.resolve()
    if not any(resolved.is_relative_to(root) for root in roots):
        raise PlanError(f'{stl_path} is outside the allowed directories '
                        f'{[str(r) for r in roots]}: move the part there or add its folder to '
                        'the planner parameter allowed_directories')
    return resolved


def check_robot(robot: str) -> str:
    """Return the robot name if it is a plain name with a config/<robot>.yaml, else raise."""
    if not ROBOT_NAME.match(robot or ''):
        raise PlanError(f'unknown robot {robot!r}: give a robot name such as ur5')
    robot_config_path(robot)
    return robot


def positive_or_none(value: float) -> Optional[float]:
    """Return value if it is > 0 (an override), else None (keep the configured value)."""
    return float(value) if value > 0.0 else None


def run_request(request: PlanRequest, config: PlannerConfig, allowed_directories: Sequence[str],
                output_root: Path, progress: Optional[Callable[[str, float], None]] = None
                ) -> PlanOutcome:
    """Check and plan one request: toolpath, joints, output files.

    Raises PlanError (or a subclass) for anything the client can fix and PlanCancelled when the
    progress callback raises it.
    """
    path = check_part_file(request.stl_path, allowed_directories)
    robot = check_robot(request.robot)
    config = config.with_overrides(layer_height_mm=positive_or_none(request.layer_height_mm),
                                   spacing_mm=positive_or_none(request.spacing_mm))
    start = time.perf_counter()
    plan = plan_file(path, config, progress)
    joints = plan_joints(plan.toolpath, robot, progress, request.part_pose)
    elapsed = time.perf_counter() - start
    output_directory = write_outputs(plan, joints, output_root, path.stem, config.up_axis)
    LOG.info('planned %s for %s in %.1f s -> %s', path, robot, elapsed, output_directory)
    return PlanOutcome(plan, joints, output_directory, elapsed)


def write_outputs(plan: Plan, joints: JointPlan, output_root: Path, stem: str,
                  up_axis: str) -> Path:
    """Write the plan folder (toolpath.csv, trajectory.csv, summary.json) under output_root.

    The folder is new for every plan: <stem>_<date>_<time>[_<n>].
    """
    base = Path(output_root).expanduser() / f'{stem}_{time.strftime("%Y%m%d_%H%M%S")}'
    folder, n = base, 1
    while folder.exists():
        folder, n = base.with_name(f'{base.name}_{n}'), n + 1
    summary = write_plan_folder(plan, folder, up_axis, joints, preview=False)
    write_summary(summary, folder / 'summary.json')
    return folder
