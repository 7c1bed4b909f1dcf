# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""One planning request of the ROS planner node, checked and run without rclpy.

The node turns service and action requests into :class:`PlanRequest`, calls :func:`run_request`
and turns the :class:`PlanOutcome` (or the error raised, sorted by :func:`failure_kind`) into a
reply whose error code is the kind's constant in the interfaces (``BUSY``, ``FILE_NOT_FOUND``...).
"""

from dataclasses import dataclass
import logging
from pathlib import Path
import re
import time
from typing import Callable, Optional, Sequence, Tuple

import numpy as np

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import (
    CollisionError, MeshError, PlanCancelled, PlanError, UnreachableError)
from curved_deposition.outputs.plan_folder import write_plan_folder, write_summary
from curved_deposition.pipeline import MODES, Plan, plan_file
from curved_deposition.robot.approach import checked_start
from curved_deposition.robot.collision import plan_checked_joints
from curved_deposition.robot.joints import JointPlan
from curved_deposition.robot.model import Robot, robot_config_path, RobotConfig
from curved_deposition.robot.registry import load_robot

LOG = logging.getLogger(__name__)
ROBOT_NAME = re.compile(r'^[a-z][a-z0-9_]*$')
OUTPUT_FILES = ('toolpath.csv', 'trajectory.csv', 'summary.json')


class RequestError(PlanError):
    """A request the node refuses before planning; kind names the reply's error code."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


def failure_kind(exc: BaseException) -> str:
    """Return the error-code name (lower case) of an exception raised while serving a request."""
    if isinstance(exc, RequestError):
        return exc.kind
    for kind, error in (('cancelled', PlanCancelled), ('bad_mesh', MeshError),
                        ('unreachable', UnreachableError), ('collision', CollisionError),
                        ('plan_failed', PlanError)):
        if isinstance(exc, error):
            return kind
    return 'internal_error'


@dataclass(frozen=True)
class PlanRequest:
    """What a client asked for.

    part_path : part file (STL, OBJ, PLY, 3MF), absolute
    robot : robot name (config/<robot>.yaml)
    mode : 'solid' or 'shell' overrides the node's parameter; '' keeps it
    layer_height_mm, spacing_mm : > 0 overrides the node's parameter, else ignored
    part_pose : (4, 4) float, part frame in part_frame (m), or None for the robot's default
        placement
    part_frame : frame of part_pose: the robot's base frame, or '' for the same
    start_state : (joint names, positions rad or m, source) where the robot is before the
        plan, taken to be at rest there: source 'start_state' (the request's; a bad one is
        refused) or 'joint_states' (the last /joint_states the node received; a bad one is
        ignored); None = home
    """

    part_path: str
    robot: str
    mode: str = ''
    layer_height_mm: float = 0.0
    spacing_mm: float = 0.0
    part_pose: Optional[np.ndarray] = None
    part_frame: str = ''
    start_state: Optional[Tuple[Sequence[str], Sequence[float], str]] = None


@dataclass(frozen=True)
class PlanOutcome:
    """A finished plan: the core's Plan and JointPlan and where the files went."""

    plan: Plan
    joints: JointPlan
    output_directory: Path
    planning_time_s: float

    def output_files(self) -> list:
        """Return the absolute paths of the files written for this plan."""
        return [str(self.output_directory / name) for name in OUTPUT_FILES
                if (self.output_directory / name).is_file()]


def check_part_file(part_path: str, allowed_directories: Sequence[str]) -> Path:
    """Return the resolved part path, or raise RequestError if it may not or cannot be read.

    The path must be absolute and lie, after resolving links, inside one of
    allowed_directories (checked before existence, so nothing outside them is revealed), and be
    a regular file. Size and format are checked when the mesh is loaded.
    """
    if not part_path:
        raise RequestError('not_allowed', 'part_path is empty: give the absolute path of a part '
                           'file (STL, OBJ, PLY or 3MF)')
    path = Path(part_path).expanduser()
    if not path.is_absolute():
        raise RequestError('not_allowed', f'part_path must be absolute, got {part_path!r}')
    roots = [Path(d).expanduser().resolve() for d in allowed_directories if d]
    if not roots:
        raise RequestError('not_allowed', 'no allowed_directories are configured: set the '
                           'planner parameter allowed_directories to the folders parts may be '
                           'read from')
    resolved = path.resolve()
    if not any(resolved.is_relative_to(root) for root in roots):
        raise RequestError('not_allowed', f'{part_path} is outside the allowed directories '
                           f'{[str(r) for r in roots]}: move the part there or add its folder '
                           'to the planner parameter allowed_directories')
    if not resolved.exists():
        raise RequestError('file_not_found', f'{path.name}: no such file ({part_path})')
    if not resolved.is_file():
        raise RequestError('file_not_found', f'{path.name}: not a regular file ({part_path})')
    return resolved


def check_robot(robot: str) -> str:
    """Return the robot name if it is a plain name with a config/<robot>.yaml, else raise."""
    if not ROBOT_NAME.match(robot or ''):
        raise RequestError('invalid_request',
                           f'unknown robot {robot!r}: give a robot name such as ur5')
    try:
        robot_config_path(robot)
    except PlanError as exc:
        raise RequestError('invalid_request', str(exc)) from exc
    return robot


def check_part_frame(frame: str, robot: str) -> None:
    """Raise RequestError unless the part pose's frame is '' or the robot's base frame."""
    base = RobotConfig.load(robot).base_frame
    if frame not in ('', base):
        raise RequestError('invalid_request', f'part_pose is in frame {frame!r}: give it in the '
                           f'{robot} base frame {base!r} (the planner does not look up TF)')


def check_mode(mode: str) -> Optional[str]:
    """Return a requested mode ('' keeps the node's: None), or raise RequestError if unknown."""
    if mode and mode not in MODES:
        raise RequestError('invalid_request', f"mode must be one of {', '.join(MODES)} (or '' "
                           f"for the planner's mode parameter), not {mode!r}")
    return mode or None


def check_start_state(state: Optional[Tuple[Sequence[str], Sequence[float], str]],
                      robot: Robot) -> Optional[np.ndarray]:
    """Return a start state's joint values (j,) in the robot's joint order, or None (home).

    Every joint of the robot once, one position each, finite and within the limits: else the
    request's start_state is refused (RequestError) and the last /joint_states ignored.
    """
    if state is None:
        return None
    names, positions, source = list(state[0]), list(state[1]), state[2]
    try:
        if len(positions) != len(names):
            raise PlanError(f'{len(names)} joint names but {len(positions)} positions')
        if sorted(names) != sorted(robot.joint_names):
            raise PlanError(f'joints {names} are not those of {robot.name} '
                            f'{list(robot.joint_names)}')
        return checked_start(robot, [positions[names.index(n)] for n in robot.joint_names])
    except PlanError as exc:
        if source != 'start_state':
            LOG.warning('ignored the last /joint_states (%s): approaching from home', exc)
            return None
        raise RequestError('invalid_request', f'start_state: {exc}') from exc


def positive_or_none(name: str, value: float) -> Optional[float]:
    """Return value if it is > 0 (an override), None if 0 (keep the configured value)."""
    if not value >= 0.0:
        raise RequestError('invalid_request', f'{name} must be > 0 (or 0 for the planner '
                           f'default), got {value:g} mm')
    return float(value) if value > 0.0 else None


def run_request(request: PlanRequest, config: PlannerConfig, allowed_directories: Sequence[str],
                output_root: Path, progress: Optional[Callable[[str, float], None]] = None
                ) -> PlanOutcome:
    """Check and plan one request: toolpath, joints, output files.

    Raises PlanError (or a subclass) for anything the client can fix and PlanCancelled when the
    progress callback raises it.
    """
    path = check_part_file(request.part_path, allowed_directories)
    robot = check_robot(request.robot)
    check_part_frame(request.part_frame, robot)
    model = load_robot(robot)
    start_joints = check_start_state(request.start_state, model)
    config = config.with_overrides(
        mode=check_mode(request.mode),
        layer_height_mm=positive_or_none('layer_height', request.layer_height_mm),
        spacing_mm=positive_or_none('spacing', request.spacing_mm))
    start = time.perf_counter()
    plan = plan_file(path, config, progress)
    joints = plan_checked_joints(plan.toolpath, plan.part, model, config, progress,
                                 request.part_pose, start_joints,
                                 request.start_state[2] if start_joints is not None else 'home')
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
