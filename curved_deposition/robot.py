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

from dataclasses import dataclass, fields, MISSING, replace
import logging
import os
from pathlib import Path
import site
import sys
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin
import yaml

from curved_deposition.config import config_dir
from curved_deposition.errors import PlanError
from curved_deposition.timing import Limits

LOG = logging.getLogger(__name__)
ERD = 'example-robot-data'
LEG_BASE_JOINTS = ('_base_x', '_base_y')           # universal joint at the base anchor
LEG_TOP_JOINTS = ('_top_x', '_top_y', '_top_z')   # gimbal at the platform anchor
FK_MAX_ITERATIONS = 60       # hexapod forward kinematics: Newton iterations ...
FK_TOLERANCE_M = 1e-12       # ... until every leg is this close to its length,
FK_STEP_M = 0.05             # ... moving the platform at most 50 mm
FK_STEP_RAD = 0.2            # ... and 0.2 rad per iteration
FK_COARSE = 32               # without a start, every 32nd row is solved from home first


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
    timing_sample_rate_hz: float
    timing_limit_margin: float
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
        typed = {k: _typed(known[k].type, v) for k, v in values.items()}
        return cls(**typed).with_overrides(**overrides)

    def with_overrides(self, **overrides: Any) -> 'RobotConfig':
        """Return a copy with the given fields replaced (None values are ignored)."""
        chosen = {k: v for k, v in overrides.items() if v is not None}
        names = {f.name: f for f in fields(self)}
        unknown = set(chosen) - set(names)
        if unknown:
            raise PlanError(f'unknown robot settings: {sorted(unknown)}')
        return replace(self, **{k: _typed(names[k].type, v) for k, v in chosen.items()})

    @property
    def placement(self) -> np.ndarray:
        """Return the default placement: (4, 4) pose of the part frame in the base frame, m."""
        return pose_matrix(self.placement_xyz_m, np.radians(self.placement_rpy_deg))


def _typed(kind: Any, value: Any) -> Any:
    """Coerce a YAML value to a dataclass field type (tuples stay nested-free, bool strict)."""
    name = kind if isinstance(kind, str) else kind.__name__
    if name == 'tuple':
        return tuple(value)
    if name == 'bool':
        if not isinstance(value, bool):
            raise PlanError(f'expected true or false, got {value!r}')
        return value
    return {'int': int, 'float': float, 'str': str}[name](value)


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
        offset = pin.SE3(pose_matrix(np.asarray(self.config.tool_offset_mm) * 1e-3,
                                     np.radians(self.config.tool_rpy_deg)))
        return model.addFrame(pin.Frame('nozzle', parent.parentJoint, parent_id,
                                        parent.placement * offset, pin.FrameType.OP_FRAME))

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
        """Actuated-joint limits from the YAML, checked against the URDF's position limits."""
        c = self.config
        limits = Limits(*(np.asarray(v, dtype=float) for v in (
            c.limits_position_lower, c.limits_position_upper, c.limits_velocity,
            c.limits_acceleration, c.limits_jerk)))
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

    def actuate(self, q_ik: np.ndarray) -> np.ndarray:
        """Actuated joint values (k, j) of IK configurations (k, nq)."""
        return np.atleast_2d(q_ik).copy()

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


class Hexapod(Robot):
    """A Stewart-Gough platform: IK on the platform pose, six legs from the anchor placements.

    base_anchors : (6, 3) m and base_rotations (6, 3, 3), world, of the base joint frames
    platform_anchors : (6, 3) m and platform_rotations (6, 3, 3), in the platform frame
    Anchor frames have z along the leg at home, so every leg angle is 0 there.
    """

    def __init__(self, config: RobotConfig):
        super().__init__(config)
        c = config
        if not (len(c.joints) == len(c.hexapod_base_anchors) == len(c.hexapod_platform_anchors)):
            raise PlanError(f'{self.name}: one base and one platform anchor per leg')
        self.platform_id = self.model.getFrameId(c.hexapod_platform_frame)
        world_platform = self._frame_pose(c.hexapod_platform_frame)
        base = [self._frame_pose(n) for n in c.hexapod_base_anchors]
        top = [np.linalg.solve(world_platform, self._frame_pose(n))
               for n in c.hexapod_platform_anchors]
        self.base_anchors = np.array([t[:3, 3] for t in base])
        self.base_rotations = np.array([t[:3, :3] for t in base])
        self.platform_anchors = np.array([t[:3, 3] for t in top])
        self.platform_rotations = np.array([t[:3, :3] for t in top])
        self.platform_nozzle = np.linalg.solve(world_platform, self._frame_pose('nozzle'))
        self.home = self._platform_pose(self.seed)
        self.base_joint_limits = self._angle_limits(LEG_BASE_JOINTS)
        self.top_joint_limits = self._angle_limits(LEG_TOP_JOINTS)

    def _angle_limits(self, suffixes: Sequence[str]) -> np.ndarray:
        """URDF limits (6, len(suffixes), 2) of the passive leg joints ``<leg><suffix>``."""
        full = self.full_model
        limits = np.empty((len(self.joint_names), len(suffixes), 2))
        for i, leg in enumerate(self.joint_names):
            for k, suffix in enumerate(suffixes):
                idx = full.joints[full.getJointId(leg + suffix)].idx_q
                limits[i, k] = full.lowerPositionLimit[idx], full.upperPositionLimit[idx]
        return limits

    def _platform_pose(self, q_ik: np.ndarray) -> np.ndarray:
        """World pose (4, 4) of the platform frame at one IK configuration."""
        rotations, positions = self._placements(q_ik, self.platform_id)
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rotations[0], positions[0]
        return pose

    def leg_vectors(self, rotations: np.ndarray,
                    positions: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return top anchors (k, 6, 3) m, lengths (k, 6) m and unit directions of the legs.

        rotations : (k, 3, 3), positions : (k, 3) m, platform poses in the world frame
        """
        top = positions[:, None, :] + self.platform_anchors @ np.swapaxes(rotations, 1, 2)
        vectors = top - self.base_anchors
        lengths = np.linalg.norm(vectors, axis=2)
        return top, lengths, vectors / lengths[..., None]

    def legs(self, rotations: np.ndarray, positions: np.ndarray) -> dict:
        """Leg state of platform poses: rotations (k, 3, 3), positions (k, 3) m, world.

        Returns lengths (k, 6) m, base universal joint angles (k, 6, 2) rad and platform
        gimbal angles (k, 6, 3) rad, the values of the legN_* joints of the URDF: the rod is
        R_base Rx(a) Ry(b), the gimbal Ry(-b) Rx(-a) R_base^T R R_platform = Rx Ry Rz.
        """
        _, lengths, units = self.leg_vectors(rotations, positions)
        local = np.einsum('lji,klj->kli', self.base_rotations, units)
        beta = np.arcsin(np.clip(local[..., 0], -1.0, 1.0))
        alpha = np.arctan2(-local[..., 1], local[..., 2])
        m = np.swapaxes(self.base_rotations, 1, 2) @ rotations[:, None] @ self.platform_rotations
        ca, sa = np.cos(alpha)[..., None], np.sin(alpha)[..., None]
        cb, sb = np.cos(beta)[..., None], np.sin(beta)[..., None]
        row1 = ca * m[..., 1, :] + sa * m[..., 2, :]            # rows of Rx(-a) m
        row2 = -sa * m[..., 1, :] + ca * m[..., 2, :]
        g0 = cb * m[..., 0, :] - sb * row2                      # rows of Ry(-b) Rx(-a) m
        g2 = sb * m[..., 0, :] + cb * row2
        top_angles = np.stack([np.arctan2(-row1[..., 2], g2[..., 2]),
                               np.arcsin(np.clip(g0[..., 2], -1.0, 1.0)),
                               np.arctan2(-g0[..., 1], g0[..., 0])], axis=-1)
        return {'lengths': lengths, 'base_angles': np.stack([alpha, beta], axis=-1),
                'top_angles': top_angles}

    def platform_frames(self, q_ik: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Platform rotations (k, 3, 3) and positions (k, 3) m, world, of IK configurations."""
        return self._placements(q_ik, self.platform_id)

    def actuate(self, q_ik: np.ndarray) -> np.ndarray:
        """Leg lengths (k, 6) m of IK configurations (k, 6): the inverse kinematics."""
        return self.leg_vectors(*self.platform_frames(q_ik))[1]

    def limit_problems(self, q_ik: np.ndarray) -> List[Tuple[int, str]]:
        """List (index, reason) of poses with a leg out of stroke or a leg joint past a limit."""
        rotations, positions = self.platform_frames(q_ik)
        return self._pose_problems(rotations, positions, self.leg_vectors(rotations,
                                                                          positions)[1])

    def checked_forward(self, q: np.ndarray, near: Optional[np.ndarray] = None
                        ) -> Tuple[np.ndarray, np.ndarray, List[Tuple[int, str]]]:
        """Return :meth:`forward` of leg lengths (k, 6) and their stroke and angle problems."""
        rotations, positions = self.platform_from_legs(np.atleast_2d(q), near)
        problems = self._pose_problems(rotations, positions, q)
        return (*self._nozzle_of_platform(rotations, positions), problems)

    def _pose_problems(self, rotations: np.ndarray, positions: np.ndarray,
                       lengths: np.ndarray) -> List[Tuple[int, str]]:
        """Stroke problems of ``lengths``, then joint-angle problems of the poses, by index."""
        problems = dict(super().sample_problems(lengths))
        state = self.legs(rotations, positions)
        for key, limits, joints in (('base_angles', self.base_joint_limits, LEG_BASE_JOINTS),
                                    ('top_angles', self.top_joint_limits, LEG_TOP_JOINTS)):
            angles = state[key]
            bad = (angles < limits[..., 0]) | (angles > limits[..., 1])
            for i in np.flatnonzero(bad.any(axis=(1, 2))):
                if int(i) not in problems:
                    leg, k = np.argwhere(bad[i])[0]
                    lo, hi = np.degrees(limits[leg, k])
                    problems[int(i)] = (f'{self.joint_names[leg]}{joints[k]} = '
                                        f'{np.degrees(angles[i, leg, k]):.1f} deg outside '
                                        f'[{lo:.0f}, {hi:.0f}] deg')
        return sorted(problems.items())

    def full_configuration(self, q_ik: np.ndarray) -> np.ndarray:
        """Full URDF configuration (nq_full,) of one pose: platform coordinates and leg joints.

        With it every legN_end frame coincides with platform_anchorN (the closed loops).
        """
        full = self.full_model
        q = pin.neutral(full)
        for name, value in zip(self.config.ik_joints, q_ik):
            q[full.joints[full.getJointId(name)].idx_q] = value
        state = self.legs(*self.platform_frames(q_ik))
        for i, leg in enumerate(self.joint_names):
            values = ([state['base_angles'][0, i, 0], state['base_angles'][0, i, 1],
                       state['lengths'][0, i]] + list(state['top_angles'][0, i]))
            names = [leg + LEG_BASE_JOINTS[0], leg + LEG_BASE_JOINTS[1], leg] + \
                [leg + s for s in LEG_TOP_JOINTS]
            for name, value in zip(names, values):
                q[full.joints[full.getJointId(name)].idx_q] = value
        return q

    def forward(self, q: np.ndarray,
                near: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
        """Nozzle rotations (k, 3, 3) and tip positions (k, 3) m, world, from leg lengths.

        See :meth:`platform_from_legs`; raises PlanError where no platform pose has the lengths.
        """
        return self._nozzle_of_platform(*self.platform_from_legs(np.atleast_2d(q), near))

    def _nozzle_of_platform(self, rotations: np.ndarray,
                            positions: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Nozzle rotations (k, 3, 3) and tips (k, 3) of platform poses."""
        nozzle = self.platform_nozzle
        return rotations @ nozzle[:3, :3], positions + rotations @ nozzle[:3, 3]

    def platform_from_legs(self, lengths: np.ndarray, near: Optional[np.ndarray] = None
                           ) -> Tuple[np.ndarray, np.ndarray]:
        """Platform rotations (k, 3, 3) and positions (k, 3) m whose legs have ``lengths``.

        Newton's method on the six lengths, batched, each step capped to FK_STEP_M / FK_STEP_RAD
        so that it walks to the assembly mode of its start instead of jumping to another. The
        start is the platform pose of ``near`` (k, 6) IK configurations if given; else every
        FK_COARSE-th row starts from home and the rest from the nearest of those.
        """
        if near is not None:
            unique, inverse = np.unique(near, axis=0, return_inverse=True)
            rotations, positions = self.platform_frames(unique)
            return self._newton(lengths, rotations[inverse], positions[inverse])
        k = len(lengths)
        home = (np.repeat(self.home[None, :3, :3], k, axis=0),
                np.repeat(self.home[None, :3, 3], k, axis=0))
        if k <= FK_COARSE:
            return self._newton(lengths, *home)
        coarse = np.arange(0, k, FK_COARSE)
        rotations, positions = self._newton(lengths[coarse], home[0][coarse], home[1][coarse])
        nearest = np.minimum((np.arange(k) + FK_COARSE // 2) // FK_COARSE, len(coarse) - 1)
        return self._newton(lengths, rotations[nearest], positions[nearest])

    def _newton(self, lengths: np.ndarray, rotations: np.ndarray,
                positions: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Newton iterations from the given platform poses (see :meth:`platform_from_legs`)."""
        rotations, positions = rotations.copy(), positions.copy()
        active = np.arange(len(lengths))
        for _ in range(FK_MAX_ITERATIONS):
            top, reached, units = self.leg_vectors(rotations[active], positions[active])
            residual = reached - lengths[active]
            moving = np.abs(residual).max(axis=1) >= FK_TOLERANCE_M
            active, top, units, residual = (active[moving], top[moving], units[moving],
                                            residual[moving])
            if not len(active):
                return rotations, positions
            arms = np.cross(top - positions[active, None, :], units)
            step = np.linalg.solve(np.concatenate([units, arms], axis=2),
                                   -residual[..., None])[..., 0]
            scale = np.minimum(1.0, np.minimum(
                FK_STEP_M / np.linalg.norm(step[:, :3], axis=1).clip(1e-300),
                FK_STEP_RAD / np.linalg.norm(step[:, 3:], axis=1).clip(1e-300)))
            step *= scale[:, None]
            positions[active] += step[:, :3]
            rotations[active] = _exp_so3(step[:, 3:]) @ rotations[active]
        raise PlanError(f'{self.name}: {len(active)} sets of leg lengths without a platform '
                        f'pose (forward kinematics did not converge, residual '
                        f'{np.abs(residual).max():.2e} m)')


def _rot_x(angle: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) about x."""
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(angle), np.zeros_like(angle)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)


def _rot_y(angle: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) about y."""
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(angle), np.zeros_like(angle)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


def _exp_so3(omega: np.ndarray) -> np.ndarray:
    """Rodrigues: rotations (k, 3, 3) of rotation vectors (k, 3)."""
    angle = np.linalg.norm(omega, axis=1)
    axis = omega / np.where(angle > 1e-15, angle, 1.0)[:, None]
    x, y, z = axis.T
    zero = np.zeros_like(x)
    skew = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1),
                     np.stack([-y, x, zero], -1)], -2)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * skew + (1.0 - c) * skew @ skew


def _is_revolute(model: pin.Model, name: str) -> bool:
    """Tell whether a 1-DOF joint is revolute (else prismatic)."""
    kind = model.joints[model.getJointId(name)].shortname()
    if 'Prismatic' in kind or kind.startswith('JointModelP'):
        return False
    if 'Revolute' in kind or kind.startswith('JointModelR'):
        return True
    raise PlanError(f'joint {name} is {kind}: only revolute and prismatic IK joints are supported')


def load_robot(robot: str, **overrides: Any) -> Robot:
    """Build the robot named ``robot`` (config/<robot>.yaml), with config overrides."""
    config = RobotConfig.load(robot, **overrides)
    kinds = {'serial': SerialArm, 'hexapod': Hexapod}
    if config.kind not in kinds:
        raise PlanError(f'{config.name}: kind must be one of {sorted(kinds)}, got {config.kind!r}')
    return kinds[config.kind](config)
