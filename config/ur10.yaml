# UR10 printing with a straight 120 mm nozzle on tool0: everything the joint stage reads about it.
# Joint values in rad, times in s; lengths in mm unless a name ends in _m (the part placement is
# in metres, like every part_pose on the robot side).
name: ur10
kind: serial
urdf: example-robot-data:robots/ur_description/urdf/ur10_robot.urdf
base_frame: base_link
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint,
         wrist_3_joint]
seed: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]   # IK start and home (rest) posture: tool down
tool:
  parent_frame: tool0
  offset_mm: [0.0, 0.0, 120.0]    # nozzle tip in tool0
  rpy_deg: [0.0, 0.0, 0.0]        # nozzle z axis = tool0 z (out of the nozzle, to the bead)
limits:                           # per joint, in the order of `joints`
  position_lower: [-6.2831, -6.2831, -3.1415, -6.2831, -6.2831, -6.2831]
  position_upper: [6.2831, 6.2831, 3.1415, 6.2831, 6.2831, 6.2831]
  # rad/s: UR10 (CB3) technical specifications, "joint ranges and speeds": base and shoulder
  # 120 deg/s, elbow and wrists 180 deg/s
  velocity: [2.0944, 2.0944, 3.1416, 3.1416, 3.1416, 3.1416]
  # rad/s^2: not published by Universal Robots; MoveIt's UR configurations time trajectories
  # with 5-10 rad/s^2; the lower end
  acceleration: [5.0, 5.0, 5.0, 5.0, 5.0, 5.0]
  # rad/s^3: published nowhere we found (UR's own moves are trapezoidal, jerk unbounded).
  # Chosen: a full acceleration reversal (2 x 5 rad/s^2) takes at least 16 ms, two CB3 control
  # cycles (125 Hz) and four 250 Hz samples: 10 / 0.016 = 625
  jerk: [625.0, 625.0, 625.0, 625.0, 625.0, 625.0]
  safety_scaling: 0.9             # plan to 90 % of the velocity, acceleration and jerk above
placement:                        # pose of the part frame in base_link (part origin on the table)
  xyz_m: [0.65, 0.17, 0.0]
  rpy_deg: [0.0, 0.0, 0.0]
  search: false                   # true: if the default is out of reach, search a placement
  search_radius_m: 0.3            # ... within this distance of the default (x, y, z)
  search_step_m: 0.05             # ... on a grid of this step, nearest first
print_speed_mm_s: 20.0            # nozzle speed along the path where the joint limits allow
ik:
  max_iterations: 60              # damped least squares iterations per point
  position_tolerance_mm: 0.005    # converged when the tip is this close (5 um; at 1 um the
  #                                 null-space pull to the seed, leaking through the damping,
  #                                 kept some poses far from the seed just outside) ...
  axis_tolerance_deg: 0.01        # ... and the nozzle axis this close
  damping: 1.0e-3                 # DLS damping (m, rad scale)
  null_gain: 0.05                 # pull of the free rotation about the nozzle axis to the seed
  stride: 32                      # solve every 32nd point (closer where the path turns),
  #                                 interpolate between and solve those as one batch
  max_joint_step_rad: 1.0         # larger joint jumps between points are branch flips: fail
  max_joint_step_m: 0.01          # the same for prismatic joints
timing:
  path_tolerance_mm: 0.1          # nozzle within this of the path at every sample
  axis_tolerance_deg: 2.0         # nozzle axis within this of the planned axis at every
  #                                 sample (the axis field keeps CONE_MARGIN_DEG, 2, inside
  #                                 its cone: geometry/axis.py)
  sample_rate_hz: 250.0           # trajectory.csv sample rate
  limit_margin: 0.95              # TOPP-RA plans to this fraction of the scaled v/a limits;
  #                                 the jerk pass and its repairs use the rest
  jerk_method: fir                # after TOPP-RA: fir (moving average of u(t)) | ruckig
  #                                 (1-D offline ruckig on u; README, Robots: measured)
approach:                         # moves before and after the path: ruckig (robot/approach.py)
  distance_mm: 20.0               # from home (or the given start state) to rest this far above
  #                                 the first path point along its nozzle axis, then down onto
  #                                 it; after the path, up this far along the last point's axis
  speed_mm_s: 20.0                # largest nozzle speed on those two lines
  return_home: true               # then back to the home posture (seed); false: stay above
collision:                        # the trajectory check (robot/collision.py)
  table_raise_m: 0.0              # the table top (horizontal in base_link) this far above the
  #                                 part's base where the default placement stands it: 0 = the
  #                                 part rests on the table; a --part-pose below it sinks the part
