# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
The hexapod (Stewart-Gough platform): leg lengths from the platform pose, and back.

The IK variables are the six platform pose coordinates of the URDF tree; the actuated joints are
the six legs, whose lengths follow from the platform pose through the Pinocchio placements of the
anchor frames (the loop closure Pinocchio cannot model). Forward kinematics from leg lengths is a
batched Newton solve on those lengths.
"""

from typing import List, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from curved_deposition.errors import PlanError
from curved_deposition.robot.model import Robot, RobotConfig

LEG_BASE_JOINTS = ('_base_x', '_base_y')           # universal joint at the base anchor
LEG_TOP_JOINTS = ('_top_x', '_top_y', '_top_z')   # gimbal at the platform anchor
FK_MAX_ITERATIONS = 60       # hexapod forward kinematics: Newton iterations ...
FK_TOLERANCE_M = 1e-12       # ... until every leg is this close to its length,
FK_STEP_M = 0.05             # ... moving the platform at most 50 mm
FK_STEP_RAD = 0.2            # ... and 0.2 rad per iteration
FK_COARSE = 32               # without a start, every 32nd row is solved from home first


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
        q_ik = np.atleast_2d(q_ik)
        return self._full_of_poses(q_ik, *self.platform_frames(q_ik))[0]

    def full_configurations(self, q: np.ndarray) -> np.ndarray:
        """Full URDF configurations (k, nq_full) at leg lengths (k, 6): platform and legs."""
        rotations, positions = self.platform_from_legs(np.atleast_2d(q))
        angles = Rotation.from_matrix(rotations).as_euler('XYZ')    # R = Rx Ry Rz
        return self._full_of_poses(np.column_stack([positions, angles]), rotations, positions)

    def _full_of_poses(self, q_ik: np.ndarray, rotations: np.ndarray,
                       positions: np.ndarray) -> np.ndarray:
        """Full configurations (k, nq_full) of IK configurations (k, 6) and their platforms."""
        full = self.full_model
        q = np.repeat(pin.neutral(full)[None], len(q_ik), axis=0)
        column = {full.names[j]: full.joints[j].idx_q for j in range(1, full.njoints)}
        for k, name in enumerate(self.config.ik_joints):
            q[:, column[name]] = q_ik[:, k]
        state = self.legs(rotations, positions)
        for i, leg in enumerate(self.joint_names):
            values = [state['base_angles'][:, i, 0], state['base_angles'][:, i, 1],
                      state['lengths'][:, i], *state['top_angles'][:, i].T]
            names = [leg + LEG_BASE_JOINTS[0], leg + LEG_BASE_JOINTS[1], leg] + \
                [leg + s for s in LEG_TOP_JOINTS]
            for name, value in zip(names, values):
                q[:, column[name]] = value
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
            rotations[active] = Rotation.from_rotvec(step[:, 3:]).as_matrix() @ rotations[active]
        raise PlanError(f'{self.name}: {len(active)} sets of leg lengths without a platform '
                        f'pose (forward kinematics did not converge, residual '
                        f'{np.abs(residual).max():.2e} m)')
