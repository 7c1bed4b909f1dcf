# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Record a plan as a rosbag2 bag in MCAP storage, with the messages the planner node publishes.

Topics: ``/deposition_path`` (nav_msgs/Path), ``/deposition_trajectory``
(trajectory_msgs/JointTrajectory, when the plan has joints), ``/deposition_extrusion`` (its
one-joint ``extruder`` JointTrajectory, when the joints carry ``bead_mm``) and
``/deposition_markers`` (visualization_msgs/MarkerArray), offered RELIABLE + TRANSIENT_LOCAL
like the node's. The messages are the node's own layouts
(:mod:`curved_deposition.outputs.messages`: metres, robot base frame, pose z axis along the
nozzle axis, markers coloured by layer) built directly as the ``rosbags`` Jazzy typestore's
classes for CDR serialisation, so neither rclpy nor any ROS message package is needed. The bag
is a folder holding ``metadata.yaml`` and ``<folder name>.mcap``: ``ros2 bag info/play`` open
the folder, Foxglove opens the ``.mcap`` file.
"""

import logging
from pathlib import Path
import shutil
import time
from typing import Optional, Union

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from curved_deposition.errors import PlanError
from curved_deposition.geometry.frames import mm_to_m, part_axes_in_base, part_points_in_base
from curved_deposition.geometry.path import Toolpath
from curved_deposition.outputs import messages
from curved_deposition.outputs.plan_folder import read_plan_folder

LOG = logging.getLogger(__name__)

PATH_TOPIC = '/deposition_path'
TRAJECTORY_TOPIC = '/deposition_trajectory'
MARKERS_TOPIC = '/deposition_markers'
EXTRUSION_TOPIC = '/deposition_extrusion'
DEFAULT_FRAME = 'base_link'
NEVER = QosTime(sec=0, nsec=0)
LATCHED = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
              NEVER, NEVER, QosLiveliness.AUTOMATIC, NEVER, False)


def _joint_arrays(joints) -> tuple:
    """Return times, positions, velocities, accelerations (finite differences if not given)."""
    times = np.asarray(joints.times, dtype=float)
    positions = np.asarray(joints.positions, dtype=float)
    velocities = getattr(joints, 'velocities', None)
    if velocities is None:
        velocities = np.gradient(positions, times, axis=0)
    accelerations = getattr(joints, 'accelerations', None)
    if accelerations is None:
        accelerations = np.gradient(velocities, times, axis=0)
    return times, positions, velocities, accelerations


def plan_messages(make: messages.Make, toolpath: Toolpath, joints=None,
                  part_pose: Optional[np.ndarray] = None, frame_id: str = DEFAULT_FRAME,
                  bead_width_mm: float = 0.4, stamp_ns: int = 0) -> dict:
    """
    Build the node's messages for a plan: topic -> message of ``make``'s classes.

    toolpath : part frame, mm
    joints : JointPlan or plan_folder.JointSamples (joint_names, times, positions and, when
        known, velocities, accelerations and bead_mm), or None for no trajectory
    part_pose : (4, 4) float, part frame in the base frame, translation m; None = identity
    """
    pose = np.eye(4) if part_pose is None else np.asarray(part_pose, dtype=float)
    head = messages.header(make, frame_id, messages.stamp(make, stamp_ns))
    points_m = part_points_in_base(toolpath.points, pose)
    result = {
        PATH_TOPIC: messages.path_message(make, points_m, part_axes_in_base(toolpath.axes, pose),
                                          head),
        MARKERS_TOPIC: messages.layer_markers(make, points_m, toolpath.layer, head,
                                              float(mm_to_m(bead_width_mm))),
    }
    if joints is not None:
        result[TRAJECTORY_TOPIC] = messages.joint_trajectory(make, joints.joint_names,
                                                             *_joint_arrays(joints), head)
        if getattr(joints, 'bead_mm', None) is not None:
            result[EXTRUSION_TOPIC] = messages.extrusion_trajectory(make, joints.times,
                                                                    joints.bead_mm, head)
    return result


def _fresh_bag_folder(path: Path) -> Path:
    """Return path, removing an earlier bag there; refuse to replace anything that is not a bag."""
    if path.exists():
        entries = {p.name for p in path.iterdir()}
        if entries != {'metadata.yaml', f'{path.name}.mcap'}:
            raise PlanError(f'{path} exists and is not a bag written here: choose another path')
        shutil.rmtree(path)
    return path


def write_mcap(source: Union[Path, str, Toolpath], path: Path, joints=None,
               part_pose: Optional[np.ndarray] = None, frame_id: Optional[str] = None,
               bead_width_mm: Optional[float] = None) -> Path:
    """
    Write a plan as an MCAP bag folder at ``path``; return the ``.mcap`` file inside it.

    source : a plan folder (toolpath.csv, summary.json, optional trajectory CSV) or a Toolpath
    joints, part_pose : as for :func:`plan_messages`; from a folder, part_pose and frame_id
        default to summary['robot'] ``part_pose`` / ``base_frame`` when it has them
    bead_width_mm : marker line width; default the plan's nozzle diameter (or spacing)
    """
    summary = {}
    if isinstance(source, Toolpath):
        toolpath = source
    else:
        plan = read_plan_folder(Path(source))
        toolpath, summary, joints = plan.toolpath, plan.summary, joints or plan.joints
    robot = summary.get('robot') or {}
    if part_pose is None and robot.get('part_pose') is not None:
        part_pose = np.array(robot['part_pose'], dtype=float)
    frame_id = frame_id or robot.get('base_frame') or DEFAULT_FRAME
    width = bead_width_mm or summary.get('nozzle_diameter_mm') or summary.get('spacing_mm', 0.4)
    stamp_ns = time.time_ns()
    store = get_typestore(Stores.ROS2_JAZZY)
    topics = plan_messages(messages.typestore_make(store), toolpath, joints, part_pose, frame_id,
                           width, stamp_ns)
    path = _fresh_bag_folder(Path(path))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, message in topics.items():
            connection = writer.add_connection(topic, message.__msgtype__, typestore=store,
                                               offered_qos_profiles=[LATCHED])
            writer.write(connection, stamp_ns, store.serialize_cdr(message, message.__msgtype__))
    LOG.info('recorded %d topics of %d path points to %s', len(topics),
             len(toolpath.points), path)
    return path / f'{path.name}.mcap'
