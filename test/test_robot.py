# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Robot models: URDF sources, the nozzle frame, the hexapod's closed loops and its kinematics."""

import numpy as np
import pinocchio as pin
import pytest

from curved_deposition.errors import PlanError
from curved_deposition.robot.model import (
    example_robot_data_dir, pose_matrix, robot_names, RobotConfig)
from curved_deposition.robot.registry import load_robot


@pytest.fixture(scope='module')
def ur5():
    """Return the UR5 of config/ur5.yaml."""
    return load_robot('ur5')


@pytest.fixture(scope='module')
def hexapod():
    """Return the hexapod of config/hexapod.yaml."""
    return load_robot('hexapod')


def random_platform_poses(hexapod, count: int, seed: int = 3) -> np.ndarray:
    """Return platform pose coordinates (count, 6) around home: +-30 mm, +-25 deg."""
    rng = np.random.default_rng(seed)
    spread = np.array([0.03, 0.03, 0.03, 0.44, 0.44, 0.44])
    return hexapod.seed + rng.uniform(-1.0, 1.0, (count, 6)) * spread


def test_every_configured_robot_loads():
    assert robot_names() == ['hexapod', 'ur10', 'ur5']
    for name in robot_names():
        robot = load_robot(name)
        assert robot.model.nq == 6
        assert len(robot.joint_names) == 6
        assert robot.sample_problems(robot.actuate(robot.seed)) == []


def test_example_robot_data_is_found_where_version_6_installs_it():
    root = example_robot_data_dir()
    assert (root / 'robots' / 'ur_description' / 'urdf' / 'ur5_robot.urdf').is_file()


def test_unknown_robot_and_settings_are_refused():
    with pytest.raises(PlanError, match='choose one of hexapod, ur10, ur5'):
        load_robot('ur3')
    with pytest.raises(PlanError, match='unknown robot settings'):
        RobotConfig.load('ur5', ik_strid=4)
    assert RobotConfig.load('ur5', print_speed_mm_s=35).print_speed_mm_s == 35.0


def test_nozzle_frame_is_the_configured_offset_from_tool0(ur5):
    q = ur5.seed + np.array([0.3, -0.2, 0.4, 0.1, -0.3, 0.7])
    pin.framesForwardKinematics(ur5.model, ur5.data, q)
    tool0 = ur5.data.oMf[ur5.model.getFrameId('tool0')]
    rotations, tips = ur5.nozzle_frames(q)
    np.testing.assert_allclose(tips[0], tool0.translation + 0.12 * tool0.rotation[:, 2],
                               atol=1e-12)
    np.testing.assert_allclose(rotations[0], tool0.rotation, atol=1e-12)


def test_nozzle_axes_point_away_from_the_material_in_the_base_frame(ur5, hexapod):
    for robot in (ur5, hexapod):
        tips, axes = robot.nozzle(robot.actuate(robot.seed))
        np.testing.assert_allclose(axes[0], [0.0, 0.0, 1.0], atol=1e-3)
    names = list(reversed(ur5.joint_names))
    order = ur5.joint_order(names)
    assert [names[i] for i in order] == list(ur5.joint_names)
    with pytest.raises(PlanError):
        ur5.joint_order(names[:5] + ['elbow'])


def test_hexapod_home_is_symmetric_with_all_leg_joints_at_zero(hexapod):
    state = hexapod.legs(hexapod.home[None, :3, :3], hexapod.home[None, :3, 3])
    np.testing.assert_allclose(state['lengths'], 0.5546, atol=1e-4)
    np.testing.assert_allclose(state['base_angles'], 0.0, atol=1e-8)   # URDF rpy digits
    np.testing.assert_allclose(state['top_angles'], 0.0, atol=1e-8)
    radii = np.linalg.norm(hexapod.base_anchors[:, :2], axis=1)
    np.testing.assert_allclose(radii, 0.30, atol=1e-9)


def test_hexapod_leg_chains_close_on_the_platform_anchors(hexapod):
    full = hexapod.full_model
    data = full.createData()
    for q_ik in random_platform_poses(hexapod, 20):
        pin.framesForwardKinematics(full, data, hexapod.full_configuration(q_ik))
        for n in range(1, 7):
            end = data.oMf[full.getFrameId(f'leg{n}_end')]
            anchor = data.oMf[full.getFrameId(f'platform_anchor{n}')]
            np.testing.assert_allclose(end.translation, anchor.translation, atol=1e-10)
            np.testing.assert_allclose(end.rotation, anchor.rotation, atol=1e-9)


def test_hexapod_forward_kinematics_inverts_the_leg_lengths(hexapod):
    poses = random_platform_poses(hexapod, 50)
    rotations, tips = hexapod.nozzle_frames(poses)
    fk_rotations, fk_tips = hexapod.forward(hexapod.actuate(poses))
    np.testing.assert_allclose(fk_tips, tips, atol=1e-10)
    np.testing.assert_allclose(fk_rotations, rotations, atol=1e-9)


def test_hexapod_limits_name_the_leg_and_joint(hexapod):
    low = hexapod.seed + [0.0, 0.0, 0.12, 0.0, 0.0, 0.0]      # platform 0.38 m below the base
    tilted = hexapod.seed + [0.0, 0.0, 0.0, 1.5, 0.0, 0.0]    # 86 deg roll
    problems = dict(hexapod.limit_problems(np.array([hexapod.seed, low, tilted])))
    assert 0 not in problems
    assert 'outside [0.4500, 0.7200]' in problems[1] and problems[1].startswith('leg')
    assert ' deg outside ' in problems[2]
    with pytest.raises(PlanError, match='did not converge'):
        hexapod.forward(np.array([[0.3, 0.7, 0.3, 0.7, 0.3, 0.7]]))


def test_pose_matrix_uses_urdf_roll_pitch_yaw():
    pose = pose_matrix([1.0, 2.0, 3.0], np.radians([0.0, 0.0, 90.0]))
    np.testing.assert_allclose(pose[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(pose[:3, 3], [1.0, 2.0, 3.0])
