# The one home of the 5-axis G-code machine: its kinematic, axis limits, filament and speeds.
# Kinematic `table_table_ac` (see curved_deposition/gcode.py): the nozzle is fixed and points
# down (its axis, from the tip into the nozzle, is machine +Z); the part sits on a C rotary table
# carried by an A tilting cradle. A rotates the cradle about the machine X axis through pivot_mm;
# C rotates the table about its own Z axis. A point p of the part frame (mm) is at machine position
#   X,Y,Z = pivot_mm + Rx(A) (c_axis_offset_mm + Rz(C) (p + part_offset_mm))
# and the nozzle axis n of the part frame must map to +Z: Rx(A) Rz(C) n = (0, 0, 1).
# Angles are right-handed about +X / +Z; a_direction / c_direction = -1 flips a controller's sign.
gcode:
  ros__parameters:
    kinematic: table_table_ac
    pivot_mm: [0.0, 0.0, 50.0]          # machine XYZ of the A axis point the C axis passes through
    c_axis_offset_mm: [0.0, 0.0, 0.0]   # C table centre (table surface) from the pivot, at A = 0
    part_offset_mm: [0.0, 0.0, 0.0]     # part frame origin on the C table, in the table frame
    x_limits_mm: [-150.0, 150.0]        # linear travel limits, machine frame
    y_limits_mm: [-150.0, 150.0]
    z_limits_mm: [-100.0, 200.0]
    a_limits_deg: [-100.0, 100.0]       # tilting cradle travel
    c_limits_deg: [-36000.0, 36000.0]   # C table travel (a wide range = continuous rotation)
    a_branch: auto                      # positive | negative: one sign of A per path; auto: the
                                        # sign that fits, or with axis_choice cone both signs
                                        # (across the pole) when a_limits_deg hold +-max_tilt
    c_hold_below_tilt_deg: 0.05         # axis_choice path: axes closer to vertical keep C
    a_direction: 1                      # +1 or -1: controller sign of A relative to Rx(A)
    c_direction: 1                      # +1 or -1: controller sign of C relative to Rz(C)
    filament_diameter_mm: 1.75
    filament_density_g_cm3: 1.24        # PLA; used for the material estimate only
    bead: rectangle                     # rectangle: spacing x layer height (the volume_ratio bead)
                                        # round: pi (nozzle / 2)^2 (the paper's Table II bead)
    print_speed_mm_s: 20.0              # nozzle speed relative to the part while depositing
    travel_speed_mm_s: 60.0             # nozzle speed relative to the part, non-depositing moves
    max_rotary_speed_deg_s: 90.0        # A and C moves are slowed to at most this
    max_rotary_accel_deg_s2: 3000.0     # A and C: feeds slow where they would accelerate more
    axis_choice: cone                   # cone: the machine's own A/C within the path's cone
                                        # (axis_tolerance_deg of the layer normal, max_tilt_deg;
                                        # C held near the pole, turning within the limits)
                                        # path: the path's own axes (C follows their azimuth)
    feed_mode: inverse_time             # inverse_time (G93: F = 1/minutes per move, exact speed)
                                        # units_per_minute (G94: F over the machine XYZ distance)
    linear_decimals: 4                  # X Y Z digits after the point (mm)
    angle_decimals: 4                   # A C digits after the point (deg)
    extrusion_decimals: 6               # E digits after the point (mm of filament, relative)
    start_gcode: ['G28']                # after the fixed G21 G90 M83 header, before the first move
    end_gcode: ['M400']                 # after the last move and the return to G94
