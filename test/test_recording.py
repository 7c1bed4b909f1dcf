# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""MCAP recording: write a plan, read it back with rosbags and rclpy, compare with the plan."""

import os
from pathlib import Path
import subprocess
import sys
import textwrap

from dome_plan import dome_toolpath, write_plan_folder
import numpy as np
import pytest
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

from curved_deposition.errors import PlanError
from curved_deposition.outputs.plan_folder import read_plan_folder
from curved_deposition.outputs.recording import (
    EXTRUSION_TOPIC, MARKERS_TOPIC, PATH_TOPIC, TRAJECTORY_TOPIC, write_mcap)
from curved_deposition.ros.conversions import path_arrays, trajectory_arrays

STORE = get_typestore(Stores.ROS2_JAZZY)
PART_POSE = np.array([[0.0, -1.0, 0.0, 0.45], [1.0, 0.0, 0.0, 0.10], [0.0, 0.0, 1.0, 0.05],
                      [0.0, 0.0, 0.0, 1.0]])


@pytest.fixture(scope='module')
def plan_dir(tmp_path_factory):
    """Write a plan folder with a trajectory CSV."""
    return write_plan_folder(tmp_path_factory.mktemp('plan'), dome_toolpath(), trajectory=True)


def _read_bag(bag: Path) -> dict:
    """Return topic -> (msgtype, deserialised message, raw CDR bytes, offered QoS) of a bag."""
    found = {}
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            found[connection.topic] = (connection.msgtype,
                                       STORE.deserialize_cdr(raw, connection.msgtype), raw,
                                       connection.ext.offered_qos_profiles)
    return found


def test_bag_holds_the_plan(plan_dir, tmp_path):
    mcap = write_mcap(plan_dir, tmp_path / 'recording', part_pose=PART_POSE, frame_id='base')
    assert mcap == tmp_path / 'recording' / 'recording.mcap'
    assert mcap.read_bytes()[:8] == b'\x89MCAP0\r\n'
    found = _read_bag(tmp_path / 'recording')
    assert {topic: kind for topic, (kind, *_) in found.items()} == {
        PATH_TOPIC: 'nav_msgs/msg/Path', TRAJECTORY_TOPIC: 'trajectory_msgs/msg/JointTrajectory',
        EXTRUSION_TOPIC: 'trajectory_msgs/msg/JointTrajectory',
        MARKERS_TOPIC: 'visualization_msgs/msg/MarkerArray'}
    plan = read_plan_folder(plan_dir)
    toolpath = plan.toolpath
    path = found[PATH_TOPIC][1]
    assert path.header.frame_id == 'base'
    points, axes = path_arrays(path)
    expected = toolpath.points * 1e-3 @ PART_POSE[:3, :3].T + PART_POSE[:3, 3]
    assert np.abs(points - expected).max() < 1e-12
    unit = toolpath.axes / np.linalg.norm(toolpath.axes, axis=1, keepdims=True)
    assert np.abs(axes - unit @ PART_POSE[:3, :3].T).max() < 1e-12
    times, positions, velocities = trajectory_arrays(found[TRAJECTORY_TOPIC][1])
    assert np.abs(times - plan.joints.times).max() < 1e-9
    assert np.array_equal(positions, plan.joints.positions)
    assert list(found[TRAJECTORY_TOPIC][1].joint_names) == list(plan.joints.joint_names)
    assert np.abs(velocities - np.gradient(positions, times, axis=0)).max() < 1e-9
    extrusion = found[EXTRUSION_TOPIC][1]
    assert list(extrusion.joint_names) == ['extruder'] and extrusion.header.frame_id == 'base'
    bead_times, bead_m, bead_rate = trajectory_arrays(extrusion)
    assert np.abs(bead_times - plan.joints.times).max() < 1e-9
    assert np.abs(bead_m[:, 0] - plan.joints.bead_mm * 1e-3).max() < 1e-12
    assert np.abs(bead_rate[:, 0] - np.gradient(bead_m[:, 0], bead_times)).max() < 1e-9
    assert bead_rate[-1, 0] > bead_rate[1, 0] > 0.0
    markers = found[MARKERS_TOPIC][1].markers
    layers = np.unique(toolpath.layer)
    assert len(markers) == len(layers) + 1 and markers[0].action == 3  # DELETEALL first
    for marker, layer in zip(markers[1:], layers):
        strip = np.array([[p.x, p.y, p.z] for p in marker.points])
        assert np.abs(strip - expected[toolpath.layer == layer]).max() < 1e-12
    assert markers[1].color.b == 1.0 and markers[-1].color.r == 1.0
    assert all(qos[0].durability == QosDurability.TRANSIENT_LOCAL
               and qos[0].reliability == QosReliability.RELIABLE for *_, qos in found.values())


def test_toolpath_without_joints_and_rewrite(tmp_path):
    toolpath = dome_toolpath(layers=2)
    write_mcap(toolpath, tmp_path / 'bag')
    write_mcap(toolpath, tmp_path / 'bag')  # an earlier bag at the same place is replaced
    found = _read_bag(tmp_path / 'bag')
    assert set(found) == {PATH_TOPIC, MARKERS_TOPIC}
    points, _ = path_arrays(found[PATH_TOPIC][1])
    assert found[PATH_TOPIC][1].header.frame_id == 'base_link'
    assert np.abs(points - toolpath.points * 1e-3).max() < 1e-12
    (tmp_path / 'mine').mkdir()
    (tmp_path / 'mine' / 'notes.txt').write_text('keep me')
    with pytest.raises(PlanError, match='not a bag'):
        write_mcap(toolpath, tmp_path / 'mine')
    assert (tmp_path / 'mine' / 'notes.txt').exists()


RCLPY_CHECK = textwrap.dedent("""
    import sys
    from rclpy.serialization import deserialize_message, serialize_message
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    from curved_deposition.outputs.plan_folder import read_plan_folder
    from curved_deposition.outputs.recording import plan_messages
    from curved_deposition.ros.conversions import ros_make
    plan = read_plan_folder(sys.argv[1])
    with Reader(sys.argv[2]) as reader:
        raw = {c.topic: bytes(data) for c, _, data in reader.messages()}
    path = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(raw['/deposition_path'],
                                                            'nav_msgs/msg/Path')
    stamp_ns = path.header.stamp.sec * 10**9 + path.header.stamp.nanosec
    ours = plan_messages(ros_make, plan.toolpath, plan.joints, None, 'base_link', 0.4, stamp_ns)
    # through the wire format on both sides (float32 colours round the same way)
    same = {topic: deserialize_message(raw[topic], type(msg))
            == deserialize_message(serialize_message(msg), type(msg))
            for topic, msg in ours.items()}
    print(same)
    sys.exit(0 if all(same.values()) and set(same) == set(raw) else 1)
""")


def test_rclpy_reads_the_bag_as_the_node_messages(plan_dir, tmp_path):
    write_mcap(plan_dir, tmp_path / 'bag', bead_width_mm=0.4)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_LOG_DIR=str(tmp_path / 'ros_log'), ROS_DOMAIN_ID='57')
    result = subprocess.run([sys.executable, '-c', RCLPY_CHECK, str(plan_dir),
                             str(tmp_path / 'bag')], env=env, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
