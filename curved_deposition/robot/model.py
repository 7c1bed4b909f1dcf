# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Robot models for the joint stage: Pinocchio models, the nozzle frame and the part placement.

A robot is described by ``config/<name>.yaml`` (its one home): the URDF source, the frame the
nozzle hangs from and its offset, the actuated joints and their position, velocity,
acceleration and jerk limits, the IK settings, the print speed and the default part placement
(pose of the part frame in the robot base frame, translation in metres as everywhere on the
robot side). Two kinds exist:

- ``serial`` (UR5, UR10 from example-robot-data): the IK variables are the actuated joints.
- ``hexapod`` (urdf/hexapod.urdf): the IK variables are the six platform pose coordinates of the
  URDF tree; the actuated joints are the six legs, whose lengths follow from the platform pose
  through the Pinocchio placements of the anchor frames (the loop closure Pinocchio cannot
  model). Forward kinematics from leg lengths is a Newton solve on those lengths.

The nozzle frame's z axis points out of the nozzle towards the bead, i.e. opposite to
``Toolpath.axes``. Arrays of rotations are (k, 3, 3), positions (k, 3) in metres.
"""

from dataclasses import dataclass, fields, MISSING
import logging
import os
from pathlib import Path
import site
import sys
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin
import yaml

from curved_deposition.config import config_dir, typed_value, with_fields
from curved_deposition.errors import PlanError
from curved_deposition.geometry.frames import mm_to_m
from curved_deposition.robot.timing import JERK_METHODS, Limits

LOG = logging.getLogger(__name__)
ERD = 'example-robot-data'


@dataclass(frozen=True)
class RobotConfig:
    """Everything the joint stage needs about one robot; values come from its YAML file.

    Field names are the YAML keys, nested sections joined with '_' (``ik: stride`` ->
    ``ik_stride``). Lengths in mm unless the name says ``_m``; joint values rad (m prismatic).
    """

    name: str
    kind: str                       # serial | hexapod
    urdf: str                       # example-robot-data:<path> | curved_deposition:<path> | file
    base_frame: str
    joints: tuple                   # actuated joints, trajectory column order
    ik_joints: tuple                # IK variables (serial: the joints; hexapod: platform pose)
    seed: tuple                     # IK start and rest posture of the IK variables
    tool_parent_frame: str
    tool_offset_mm: tuple           # nozzle tip in the parent frame
    tool_rpy_deg: tuple             # nozzle frame orientation in the parent frame
    limits_position_lower: tuple
    limits_position_upper: tuple
    limits_velocity: tuple
    limits_acceleration: tuple
    limits_jerk: tuple
    limits_safety_scaling: float    # velocity, acceleration and jerk are planned to this x them
    placement_xyz_m: tuple          # part frame origin in the base frame
    placement_rpy_deg: tuple        # part frame orientation in the base frame (URDF rpy)
    placement_search: bool          # search a reachable placement when the default fails
    placement_search_radius_m: float
    placement_search_step_m: float
    print_speed_mm_s: float
    ik_max_iterations: int
    ik_position_tolerance_mm: float
    ik_axis_tolerance_deg: float
    ik_damping: float
    ik_null_gain: float
    ik_stride: int
    ik_max_joint_step_rad: float
    ik_max_joint_step_m: float
    timing_path_tolerance_mm: float
    timing_axis_tolerance_deg: float  # sampled nozzle axis within this of the planned axis
    timing_sample_rate_hz: float
    timing_limit_margin: float
    timing_jerk_method: str         # fir | ruckig (robot/timing.py)
    approach_distance_mm: float     # the nozzle comes down onto the path (and leaves it) along
    #                                 its axis from this far (robot/approach.py)
    approach_speed_mm_s: float      # largest nozzle speed on those lines
    approach_return_home: bool      # after the retreat, return to the home posture (seed)
    collision_table_raise_m: float  # table top above the default-placed part's base (collision.py)
    hexapod_platform_frame: str = ''
    hexapod_base_anchors: tuple = ()
    hexapod_platform_anchors: tuple = ()

    @classmethod
    def load(cls, robot: str, **overrides: Any) -> 'RobotConfig':
        """Read ``config/<robot>.yaml`` (or a YAML path), then apply overrides (None ignored)."""
        path = Path(robot) if robot.endswith(('.yaml', '.yml')) else robot_config_path(robot)
        with open(path, encoding='utf-8') as stream:
            values = flatten_sections(yaml.safe_load(stream) or {})
        known = {f.name: f for f in fields(cls)}
        unknown = set(values) - set(known)
        if unknown:
            raise PlanError(f'{path}: unknown robot settings {sorted(unknown)}')
        values.setdefault('ik_joints', values.get('joints'))
        required = {n for n, f in known.items() if f.default is MISSING}
        missing = required - set(values)
        if missing:
            raise PlanError(f'{path}: missing robot settings {sorted(missing)}')
        typed = {k: typed_value(known[k].type, v) for k, v in values.items()}
        return cls(**typed).with_overrides(**overrides)

    def with_overrides(self, **overrides: Any) -> 'RobotConfig':
        """Return a copy with the given fields replaced (None values are ignored)."""
        return with_fields(self, 'robot settings', **overrides)

    @property
    def placement(self) -> np.ndarray:
        """Return the default placement: (4, 4) pose of the part frame in the base frame, m."""
        return pose_matrix(self.placement_xyz_m, np.radians(self.placement_rpy_deg))


def flatten_sections(data: dict, prefix: str = '') -> dict:
    """Flatten nested YAML mappings into ``section_key`` names."""
    flat = {}
    for key, value in data.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten_sections(value, name + '_'))
        else:
            flat[name] = value
    return flat


def robot_names() -> List[str]:
    """Return the robots configured in config/: the YAML files with a top-level ``urdf``."""
    names = []
    for path in sorted(config_dir().glob('*.yaml')):
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
        if isinstance(data, dict) and 'urdf' in data:
            names.append(path.stem)
    return names


def robot_config_path(robot: str) -> Path:
    """Return ``config/<robot>.yaml``, or raise PlanError naming the robots that exist."""
    if robot not in robot_names():
        raise PlanError(f'unknown robot {robot!r}: choose one of {", ".join(robot_names())}')
    return config_dir() / f'{robot}.yaml'


def pose_matrix(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    """Return the (4, 4) transform of a translation and URDF roll-pitch-yaw angles (rad)."""
    matrix = np.eye(4)
    matrix[:3, :3] = pin.rpy.rpyToMatrix(*map(float, rpy))
    matrix[:3, 3] = np.asarray(xyz, dtype=float)
    return matrix


def example_robot_data_dir() -> Path:
    """Locate the example-robot-data share folder (the one holding ``robots/``).

    example-robot-data 6 from PyPI ships data only, under ``site-packages/cmeel.prefix/share``;
    a ROS or robotpkg install puts it under ``<prefix>/share``. ``EXAMPLE_ROBOT_DATA_DIR``
    overrides the search.
    """
    override = os.environ.get('EXAMPLE_ROBOT_DATA_DIR')
    roots = [Path(override)] if override else []
    roots.append(Path(pin.__file__).resolve().parents[4] / 'share' / ERD)  # cmeel.prefix
    sites = list(site.getsitepackages()) + [site.getusersitepackages()] + sys.path
    roots += [Path(s) / 'cmeel.prefix' / 'share' / ERD for s in sites if s]
    roots += [Path(sys.prefix) / 'share' / ERD, Path('/opt/openrobots/share') / ERD]
    for root in roots:
        if (root / 'robots').is_dir():
            return root
    raise FileNotFoundError(f'cannot find {ERD}: install it (pip install example-robot-data) or '
                            'set EXAMPLE_ROBOT_DATA_DIR to its share folder')


def resolve_urdf(source: str) -> Path:
    """Return the URDF file of a config ``urdf`` entry.

    ``example-robot-data:robots/...`` is inside example-robot-data, ``curved_deposition:urdf/...``
    inside this package (source tree or installed share); anything else is a file path.
    """
    package, sep, rest = source.partition(':')
    if sep and package == ERD:
        path = example_robot_data_dir() / rest
    elif sep and package == 'curved_deposition':
        path = config_dir().parent / rest
    else:
        path = Path(source).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f'URDF {source!r} not found at {path}')
    return path


class Robot:
    """A robot's IK model (Pinocchio, IK variables only) with the nozzle frame and limits.

    ``model``/``data`` hold only the IK variables (nq == nv, no quaternions); ``full_model`` is
    the whole URDF tree. Targets and frames are expressed in the model's world frame, which
    ``world_from_base`` maps to from the robot base frame.
    """

    def __init__(self, config: RobotConfig):
        if config.timing_jerk_method not in JERK_METHODS:
            raise PlanError(f'{config.name}: timing jerk_method {config.timing_jerk_method!r} '
                            f'is not one of {", ".join(JERK_METHODS)}')
        self.config = config
        self.name = config.name
        self.urdf_path = resolve_urdf(config.urdf)
        self.full_model = pin.buildModelFromUrdf(str(self.urdf_path))
        self.model = self._reduced(self.full_model, config.ik_joints)
        self.nozzle_id = self._add_nozzle(self.model)
        self.data = self.model.createData()
        self.joint_names = tuple(config.joints)
        self.base_frame = config.base_frame
        self.world_from_base = self._frame_pose(config.base_frame, fixed=True)
        self.seed = np.asarray(config.seed, dtype=float)
        self.ik_revolute = np.array([_is_revolute(self.model, n) for n in config.ik_joints])
        self.limits = self._limits()
        self.ik_lower = self.model.lowerPositionLimit.copy()
        self.ik_upper = self.model.upperPositionLimit.copy()
        for k, name in enumerate(config.ik_joints):   # actuated IK joints: the YAML limits
            if name in self.joint_names:
                self.ik_lower[k] = self.limits.lower[self.joint_names.index(name)]
                self.ik_upper[k] = self.limits.upper[self.joint_names.index(name)]
        if len(self.seed) != self.model.nq:
            raise PlanError(f'{self.name}: seed has {len(self.seed)} values for '
                            f'{self.model.nq} IK joints')

    @staticmethod
    def _reduced(full: pin.Model, keep: Sequence[str]) -> pin.Model:
        """Lock every joint that is not an IK variable; order the variables as ``keep``."""
        missing = [n for n in keep if not full.existJointName(n)]
        if missing:
            raise PlanError(f'URDF has no joints {missing}')
        lock = [j for j in range(1, full.njoints) if full.names[j] not in keep]
        model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full.copy()
        order = [model.names[j] for j in range(1, model.njoints)]
        if order != list(keep) or model.nq != model.nv:
            raise PlanError(f'IK joints must be 1-DOF joints listed in tree order, got {order}')
        return model

    def _add_nozzle(self, model: pin.Model) -> int:
        """Add the ``nozzle`` frame at the configured offset from the tool parent frame."""
        parent_name = self.config.tool_parent_frame
        if not model.existFrame(parent_name):
            raise PlanError(f'{self.name}: no frame {parent_name!r} for the nozzle')
        parent_id = model.getFrameId(parent_name)
        parent = model.frames[parent_id]
        return model.addFrame(pin.Frame('nozzle', parent.parentJoint, parent_id,
                                        parent.placement * self.tool_placement,
                                        pin.FrameType.OP_FRAME))

    @property
    def tool_placement(self) -> pin.SE3:
        """Return the nozzle frame in the tool parent frame (the configured offset), m."""
        return pin.SE3(pose_matrix(mm_to_m(self.config.tool_offset_mm),
                                   np.radians(self.config.tool_rpy_deg)))

    def _frame_pose(self, name: str, fixed: bool = False) -> np.ndarray:
        """Return the world pose (4, 4) of an IK-model frame at the neutral configuration.

        fixed : require a frame that no IK joint moves (the base frame)
        """
        if not self.model.existFrame(name):
            raise PlanError(f'{self.name}: no frame {name!r}')
        if fixed and self.model.frames[self.model.getFrameId(name)].parentJoint != 0:
            raise PlanError(f'{self.name}: base frame {name!r} moves with the joints')
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        return self.data.oMf[self.model.getFrameId(name)].homogeneous.copy()

    def _limits(self) -> Limits:
        """Actuated-joint limits from the YAML, checked against the URDF's position limits.

        Velocity, acceleration and jerk are the YAML's (the manufacturer's) times
        ``limits.safety_scaling``: the trajectory never goes beyond the scaled values.
        """
        c = self.config
        if not 0.0 < c.limits_safety_scaling <= 1.0:
            raise PlanError(f'{self.name}: limits.safety_scaling must be in (0, 1], got '
                            f'{c.limits_safety_scaling}')
        scale = c.limits_safety_scaling
        limits = Limits(np.asarray(c.limits_position_lower, dtype=float),
                        np.asarray(c.limits_position_upper, dtype=float),
                        *(scale * np.asarray(v, dtype=float) for v in (
                            c.limits_velocity, c.limits_acceleration, c.limits_jerk)))
        if any(len(v) != len(self.joint_names) for v in limits.arrays()):
            raise PlanError(f'{self.name}: every limit list needs {len(self.joint_names)} values')
        for k, name in enumerate(self.joint_names):
            j = self.full_model.getJointId(name)
            lo = self.full_model.lowerPositionLimit[self.full_model.joints[j].idx_q]
            hi = self.full_model.upperPositionLimit[self.full_model.joints[j].idx_q]
            if limits.lower[k] < lo - 1e-9 or limits.upper[k] > hi + 1e-9:
                raise PlanError(f'{self.name}: {name} limits [{limits.lower[k]}, '
                                f'{limits.upper[k]}] exceed the URDF range [{lo}, {hi}]')
        return limits

    # --- kinematics ---------------------------------------------------------------------------
    def nozzle_frames(self, q_ik: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Nozzle rotations (k, 3, 3) and tip positions (k, 3) m, world, of IK configurations."""
        return self._placements(q_ik, self.nozzle_id)

    def _placements(self, q_ik: np.ndarray, frame_id: int) -> Tuple[np.ndarray, np.ndarray]:
        """World rotations (k, 3, 3) and positions (k, 3) of one frame at each configuration."""
        q_ik = np.atleast_2d(q_ik)
        rotations = np.empty((len(q_ik), 3, 3))
        positions = np.empty((len(q_ik), 3))
        model, data = self.model, self.data
        for k, q in enumerate(q_ik):
            pin.forwardKinematics(model, data, q)
            placement = pin.updateFramePlacement(model, data, frame_id)
            rotations[k] = placement.rotation
            positions[k] = placement.translation
        return rotations, positions

    @property
    def home_joints(self) -> np.ndarray:
        """Return the home posture (j,) in actuated joints: the config's rest posture (seed)."""
        return self.actuate(self.seed)[0]

    def actuate(self, q_ik: np.ndarray) -> np.ndarray:
        """Actuated joint values (k, j) of IK configurations (k, nq)."""
        return np.atleast_2d(q_ik).copy()

    def full_configurations(self, q: np.ndarray) -> np.ndarray:
        """Return ``full_model`` configurations (k, nq) of actuated values (k, j), rest neutral."""
        q = np.atleast_2d(q)
        full = np.repeat(pin.neutral(self.full_model)[None], len(q), axis=0)
        for k, name in enumerate(self.joint_names):
            full[:, self.full_model.joints[self.full_model.getJointId(name)].idx_q] = q[:, k]
        return full

    def forward(self, q: np.ndarray,
                near: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
        """Nozzle rotations (k, 3, 3) and tip positions (k, 3) m, world, of actuated values.

        near : (k, nq) IK configurations close to each row, a start for robots whose forward
            kinematics is iterative (ignored here)
        """
        return self.nozzle_frames(q)

    def limit_problems(self, q_ik: np.ndarray) -> List[Tuple[int, str]]:
        """(index, reason) of IK configurations that break a joint limit."""
        return self.sample_problems(self.actuate(q_ik))

    def checked_forward(self, q: np.ndarray, near: Optional[np.ndarray] = None
                        ) -> Tuple[np.ndarray, np.ndarray, List[Tuple[int, str]]]:
        """Return :meth:`forward` of actuated values (k, j) and their limit problems."""
        return (*self.forward(q, near), self.sample_problems(q))

    def sample_problems(self, q: np.ndarray) -> List[Tuple[int, str]]:
        """(index, reason) of actuated configurations (k, j) that break a joint limit."""
        low = q < self.limits.lower - 1e-9
        high = q > self.limits.upper + 1e-9
        problems = []
        for i in np.flatnonzero((low | high).any(axis=1)):
            k = int(np.flatnonzero(low[i] | high[i])[0])
            problems.append((int(i), f'{self.joint_names[k]} = {q[i, k]:.4f} outside '
                             f'[{self.limits.lower[k]:.4f}, {self.limits.upper[k]:.4f}]'))
        return problems

    # --- base frame and the executor's view ---------------------------------------------------
    def base_to_world(self, points: np.ndarray,
                      vectors: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Map base-frame points (n, 3) m and directions (n, 3) into the model world frame."""
        t = self.world_from_base
        return points @ t[:3, :3].T + t[:3, 3], vectors @ t[:3, :3].T

    def world_to_base(self, points: np.ndarray,
                      vectors: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Map world points (n, 3) m and directions (n, 3) into the robot base frame."""
        t = self.world_from_base
        return (points - t[:3, 3]) @ t[:3, :3], vectors @ t[:3, :3]

    def nozzle(self, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Nozzle tip positions (k, 3) m and unit nozzle axes (k, 3) in the base frame.

        q : (k, j) actuated joint values, rad or m, in ``joint_names`` order, best in path
            order (the hexapod's forward kinematics starts each row from a nearby one)
        The axes point away from the deposited material, as ``Toolpath.axes``.
        """
        rotations, positions = self.forward(np.atleast_2d(np.asarray(q, dtype=float)))
        return self.world_to_base(positions, -rotations[:, :, 2])

    def joint_order(self, names: Sequence[str]) -> np.ndarray:
        """Column indices that put a trajectory with joint ``names`` in ``joint_names`` order."""
        names = list(names)
        if sorted(names) != sorted(self.joint_names):
            raise PlanError(f'trajectory joints {names} are not the joints of {self.name} '
                            f'{list(self.joint_names)}')
        return np.array([names.index(n) for n in self.joint_names])


class SerialArm(Robot):
    """A serial arm: the IK variables are the actuated joints."""


def _is_revolute(model: pin.Model, name: str) -> bool:
    """Tell whether a 1-DOF joint is revolute (else prismatic)."""
    kind = model.joints[model.getJointId(name)].shortname()
    if 'Prismatic' in kind or kind.startswith('JointModelP'):
        return False
    if 'Revolute' in kind or kind.startswith('JointModelR'):
        return True
    raise PlanError(f'joint {name} is {kind}: only revolute and prismatic IK joints are supported')
