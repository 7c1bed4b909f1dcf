# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
The plan's ROS messages, built without importing ROS: Path, JointTrajectory, MarkerArray.

Every builder takes ``make(type_name, **fields)``, which returns a message of a ROS type name such
as ``'nav_msgs/msg/Path'``: the ROS nodes pass one that builds the generated rclpy classes
(``ros.conversions.ros_make``), the MCAP recorder one that builds the rosbags typestore's
(:func:`typestore_make`). Arrays come in in metres and radians, robot base frame; each pose's
z axis points along the nozzle axis.
"""

from typing import Any, Callable, Optional, Sequence, Tuple

import numpy as np

from curved_deposition.geometry.frames import axis_quaternions, layer_colour, mm_to_m

Make = Callable[..., Any]
NS_PER_S = 1_000_000_000
EXTRUDER = 'extruder'     # the one joint of /deposition_extrusion
# visualization_msgs/Marker constants
LINE_STRIP, ADD, DELETEALL = 4, 0, 3


def stamp(make: Make, nanoseconds: int = 0) -> Any:
    """Return a builtin_interfaces/Time of a count of nanoseconds."""
    return make('builtin_interfaces/msg/Time', sec=nanoseconds // NS_PER_S,
                nanosec=nanoseconds % NS_PER_S)


def duration(make: Make, seconds: float) -> Any:
    """Return the builtin_interfaces/Duration of a non-negative time in seconds."""
    ns = int(round(seconds * NS_PER_S))
    return make('builtin_interfaces/msg/Duration', sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def header(make: Make, frame_id: str, time: Optional[Any] = None) -> Any:
    """Return a std_msgs/Header with the given frame and stamp (zero stamp when None)."""
    return make('std_msgs/msg/Header', frame_id=frame_id,
                stamp=stamp(make) if time is None else time)


def path_message(make: Make, points_m: np.ndarray, axes: np.ndarray, head: Any) -> Any:
    """Build a nav_msgs/Path from base-frame points (n, 3) m and unit nozzle axes (n, 3)."""
    poses = [make('geometry_msgs/msg/PoseStamped', header=head, pose=make(
        'geometry_msgs/msg/Pose',
        position=make('geometry_msgs/msg/Point', x=px, y=py, z=pz),
        orientation=make('geometry_msgs/msg/Quaternion', x=qx, y=qy, z=qz, w=qw)))
        for (px, py, pz), (qx, qy, qz, qw) in zip(np.asarray(points_m, dtype=float).tolist(),
                                                  axis_quaternions(axes).tolist())]
    return make('nav_msgs/msg/Path', header=head, poses=poses)


def joint_trajectory(make: Make, joint_names: Sequence[str], times: np.ndarray,
                     positions: np.ndarray, velocities: np.ndarray, accelerations: np.ndarray,
                     head: Any) -> Any:
    """
    Build a trajectory_msgs/JointTrajectory from sampled joint states.

    times : (k,) float, s from the start
    positions, velocities, accelerations : (k, j) float, rad (m if prismatic), per s, per s²
    """
    points = [make('trajectory_msgs/msg/JointTrajectoryPoint', positions=q, velocities=v,
                   accelerations=a, effort=np.zeros(0), time_from_start=duration(make, t))
              for t, q, v, a in zip(np.asarray(times, dtype=float).tolist(),
                                    np.asarray(positions, dtype=float),
                                    np.asarray(velocities, dtype=float),
                                    np.asarray(accelerations, dtype=float))]
    return make('trajectory_msgs/msg/JointTrajectory', header=head,
                joint_names=list(joint_names), points=points)


def extrusion_profile(times: np.ndarray, bead_mm: np.ndarray) -> Tuple[np.ndarray, ...]:
    """Bead laid (k,) mm, its rate mm/s and the rate's change mm/s^2 at sample times (k,) s.

    What an extruder follows: its flow is the rate times the bead cross-section.
    """
    rate = np.gradient(bead_mm, times)
    return np.asarray(bead_mm, dtype=float), rate, np.gradient(rate, times)


def extrusion_trajectory(make: Make, times: np.ndarray, bead_mm: np.ndarray, head: Any) -> Any:
    """Build /deposition_extrusion: a JointTrajectory of EXTRUDER, metres of bead laid, m/s."""
    bead, rate, change = (mm_to_m(v)[:, None] for v in extrusion_profile(times, bead_mm))
    return joint_trajectory(make, (EXTRUDER,), times, bead, rate, change, head)


def layer_markers(make: Make, points_m: np.ndarray, layer: np.ndarray, head: Any,
                  width_m: float) -> Any:
    """
    Build a MarkerArray: the path as one LINE_STRIP per layer, coloured by layer.

    points_m : (n, 3) float, m, base frame, execution order
    layer : (n,) int, layer index of each point
    The first marker deletes the markers of an earlier plan.
    """
    points_m = np.asarray(points_m, dtype=float)
    layer = np.asarray(layer)
    values = np.unique(layer)
    markers = [make('visualization_msgs/msg/Marker', header=head, ns='deposition',
                    action=DELETEALL)]
    for rank, value in enumerate(values.tolist()):
        r, g, b, a = layer_colour(rank, len(values))
        markers.append(make(
            'visualization_msgs/msg/Marker', header=head, ns='deposition', id=rank,
            type=LINE_STRIP, action=ADD,
            pose=make('geometry_msgs/msg/Pose', position=make('geometry_msgs/msg/Point'),
                      orientation=make('geometry_msgs/msg/Quaternion', w=1.0)),
            scale=make('geometry_msgs/msg/Vector3', x=width_m),
            color=make('std_msgs/msg/ColorRGBA', r=r, g=g, b=b, a=a),
            points=[make('geometry_msgs/msg/Point', x=x, y=y, z=z)
                    for x, y, z in points_m[layer == value].tolist()]))
    return make('visualization_msgs/msg/MarkerArray', markers=markers)


def typestore_make(store) -> Make:
    """Return a ``make`` for a rosbags typestore: unset fields get their ROS defaults."""
    def make(type_name: str, **fields: Any) -> Any:
        values = {name: _default(store, kind) for name, kind in store.fielddefs[type_name][1]
                  if name not in fields}
        if type_name == 'geometry_msgs/msg/Quaternion' and 'w' not in fields:
            values['w'] = 1.0
        return store.types[type_name](**values, **fields)
    return make


def _default(store, kind: tuple) -> Any:
    """Return the ROS default value of a typestore field type."""
    node, detail = kind
    name = getattr(node, 'name', node)
    if name == 'NAME':
        return typestore_make(store)(detail)
    if name == 'BASE':
        base = detail[0]
        return '' if base == 'string' else False if base == 'bool' else 0
    element, count = detail
    if getattr(element[0], 'name', element[0]) == 'BASE' and element[1][0] != 'string':
        return np.zeros(count if name == 'ARRAY' else 0, dtype=element[1][0])
    return [_default(store, element) for _ in range(count if name == 'ARRAY' else 0)]
