# Hexapod (Stewart-Gough) deposition platform of urdf/hexapod.urdf: the base hangs from an overhead
# frame, the platform carries the nozzle pointing down at a fixed bed (nozzle-on-platform).
# The IK solves the six platform pose coordinates; the actuated joints are the six legs (m).
# Joint values in m (legs) and rad, times in s; lengths in mm unless a name ends in _m.
name: hexapod
kind: hexapod
urdf: curved_deposition:urdf/hexapod.urdf
base_frame: base_link
joints: [leg1, leg2, leg3, leg4, leg5, leg6]
ik_joints: [platform_x, platform_y, platform_z, platform_roll, platform_pitch, platform_yaw]
seed: [0.0, 0.0, -0.5, 0.0, 0.0, 0.0]    # home: platform level 0.5 m below the base
hexapod:
  platform_frame: platform
  base_anchors: [base_anchor1, base_anchor2, base_anchor3, base_anchor4, base_anchor5,
                 base_anchor6]
  platform_anchors: [platform_anchor1, platform_anchor2, platform_anchor3, platform_anchor4,
                     platform_anchor5, platform_anchor6]
tool:
  parent_frame: platform
  offset_mm: [0.0, 0.0, -50.0]    # nozzle tip 50 mm below the platform centre
  rpy_deg: [180.0, 0.0, 0.0]      # nozzle z axis points down, out of the nozzle
limits:                           # per leg: stroke (URDF range 0.45 .. 0.72 m) and dynamics
  position_lower: [0.45, 0.45, 0.45, 0.45, 0.45, 0.45]
  position_upper: [0.72, 0.72, 0.72, 0.72, 0.72, 0.72]
  # This hexapod is a model, not a product: design values for a ball-screw leg, no datasheet
  # (1 m/s^2 reaches 50 mm/s within 1.25 mm of stroke).
  velocity: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05]    # m/s
  acceleration: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]      # m/s^2
  # m/s^3: as for the UR5, a full acceleration reversal in at least 16 ms: 2 x 1 / 0.016
  jerk: [125.0, 125.0, 125.0, 125.0, 125.0, 125.0]
  safety_scaling: 0.9             # plan to 90 % of the velocity, acceleration and jerk above
placement:                        # pose of the part frame in base_link: bed 0.57 m below the base
  xyz_m: [0.0, 0.0, -0.57]
  rpy_deg: [0.0, 0.0, 0.0]
  search: false
  search_radius_m: 0.05
  search_step_m: 0.01
print_speed_mm_s: 20.0
ik:
  max_iterations: 60
  position_tolerance_mm: 0.005    # as for the arms
  axis_tolerance_deg: 0.01
  damping: 1.0e-3
  null_gain: 0.05                 # keeps the platform yaw (rotation about the nozzle) near home
  stride: 32
  max_joint_step_rad: 1.0
  max_joint_step_m: 0.05          # platform travel per point (a 50 mm nozzle swings it)
timing:
  path_tolerance_mm: 0.1
  axis_tolerance_deg: 2.0         # nozzle axis within this of the planned axis at every
  #                                 sample (the axis field keeps CONE_MARGIN_DEG, 2, inside
  #                                 its cone: geometry/axis.py)
  sample_rate_hz: 250.0
  limit_margin: 0.95              # TOPP-RA plans to this fraction of the scaled v/a limits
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
