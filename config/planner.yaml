# The one home of the planner's parameters and their defaults.
# The ROS node declares each of these once; the library and the CLI read the same file.
# Geometry is in millimetres (the part file's units); the ROS boundary converts to metres.
planner:
  ros__parameters:
    # --- mesh loading ---
    up_axis: z                  # z | y: the axis that points up in the part file
    max_faces: 2000000          # refuse parts larger than this (faces)
    max_file_mb: 200.0          # refuse files larger than this (MiB)
    hole_fill_max_edges: 8      # holes bounded by at most this many edges are filled as a repair
    # --- layers ---
    layer_height_mm: 0.4        # distance between consecutive layers along their normal
    layer_method: level_set     # level_set | propagation (Eq. 1) | flat
    upward_normal_z: 0.05       # faces whose unit normal has z above this form the upper surface
    horizontal_normal_z: 0.999  # faces above this count as flat (no curvature) for mixed layers
    area_tolerance_mm2: 1.0e-6  # faces under this area are dropped (the paper's area tolerance)
    grid_cells_max: 200000      # distance-field samples for level-set layers (step h/4..h)
    skin_layers: 3              # a top curved layers of one depth would split into islands gets
    #                             this many layers parallel to it, graded ones below (graded.py)
    # --- flattening ---
    flatten_method: arap        # arap | lscm | isomap | landmark_isomap | smacof
    landmarks: 200              # landmarks for landmark_isomap
    isomap_max_vertices: 3000   # full Isomap above this size switches to landmark_isomap
    # --- fill ---
    nozzle_diameter_mm: 0.4     # bead width; also the paper's bead cross-section diameter
    spacing_mm: 0.4             # distance between adjacent rings (nozzle width at 100 % fill)
    fill_percent: 100.0         # below 100 widens the spacing: spacing / (fill_percent / 100)
    ring_method: geodesic       # geodesic (heat-method iso-lines on the layer) | offset (flat polygon offsets)
    # --- path ---
    max_tilt_deg: 60.0          # nozzle axis is limited to this angle from +Z
    axis_tolerance_deg: 15.0    # the axis may lean this far off the layer normal (bead still on it)
    axis_smoothing_mm: 5.0      # Gaussian sigma (mm of path) of the axis field within that cone;
    #                             0 = the layer normal at every point (the UR5 then lays the star
    #                             at 8 mm/s instead of 17: its wrist's acceleration binds)
    axis_method: least_acceleration  # least_acceleration (least |a''| in the cone, flat layers
    #                             vertical: geometry/axis_fit.py) | gaussian (the sigma above)
    # --- sub-volumes: a vertical nozzle must miss what is printed (decompose.py) ---
    nozzle_cone_deg: 40.0       # half-angle of the nozzle cone from its tip, degrees
    nozzle_length_mm: 8.0       # height of the cone above the tip; the holder starts there
    holder_radius_mm: 12.0      # radius of the holder (heater block, carriage), a cylinder
    travel_lift_mm: 1.0         # a travel move between layers that would pass through printed
    #                             material rises this far above it (0 = straight travel)
    # --- checks ---
    top_surface_samples: 2000   # points on the followable upward faces for summary.json's
    #                             top_surface error (geometry/surface_error.py); 0 = not measured
    # --- collision check of the robot's trajectory (robot/collision.py) ---
    collision_tip_mm: 0.6       # the nozzle cone is checked against the part and the table from
    #                             this far above the beads at its tip (their top: half a bead and
    #                             half a path step above it); below, it lays its bead. Tilted 15
    #                             deg off the layer normal, the 40 deg cone stays clear of a flat
    #                             layer's beads around the tip (0.75 x 0.6 mm - bead / 4 above)
    # --- processes ---
    workers: 0                  # processes sharing the per-layer work (level sets, rings, fills):
    #                             0 = one per usable core (at most 8), 1 = all in the planning process
    workers_min_path_m: 20.0    # parts whose path is shorter (estimated: volume / (spacing x
    #                             layer height)) plan in one process: a helper's start (1.3 s
    #                             of imports) would cost more than it saves
    # --- mode ---
    mode: solid                 # solid (curved layers filling a closed part) | shell (one wall climbing an open surface)
    # --- shell mode (the surface is the wall's mid-surface; see geometry/shell.py) ---
    walls: 1                    # beads side by side across the wall (1 = one continuous spiral)
    min_layer_height_mm: 0.2    # thinnest bead between consecutive wall turns
    max_layer_height_mm: 0.6    # thickest bead; the turn count is chosen to stay within both
    start_boundary: lowest      # rim the wall starts from: lowest, or a loop number (0 = lowest point)
    mid_surface_max_thickness_mm: 5.0  # a closed part thinner than this is printed along its mid-surface
    fragment_max_share: 0.002   # separate surface pieces below this share of the file's area are dropped (listed in repairs); larger ones are printed, each as its own wall
    # --- ROS planner node only (the library and the CLI ignore these) ---
    robot: ur5                  # robot of a request that names none (config/<robot>.yaml)
    frame_id: ''                # frame of /deposition_path and markers; '' = the robot's base frame
    allowed_directories: ['~', '/tmp']  # part files must lie inside one of these folders
    output_directory: '~/.ros/curved_deposition'  # each plan's files go to a new folder here
    execute: false              # true: send each plan to controller_action, wait for its result
    #                             (the executor then runs with play_topic: false)
    controller_action: /executor/follow_joint_trajectory  # a FollowJointTrajectory server; a UR:
    #                             /scaled_joint_trajectory_controller/follow_joint_trajectory
# The simulated loopback executor (ROS node `executor`).
executor:
  ros__parameters:
    robot: ur5                  # robot model for forward kinematics of the executed nozzle path
    time_scale: 1.0             # trajectory seconds per wall-clock second (10 = ten times faster)
    max_run_s: 0.0              # > 0: run faster than time_scale when needed to end within this
    publish_rate_hz: 50.0       # rate of /joint_states, the nozzle pose and progress
    play_topic: true            # play each /deposition_trajectory; false beside a planner that
    #                             sends its plans to the action (execute: true)
    # --- the FollowJointTrajectory action, run as joint_trajectory_controller does ---
    control_rate_hz: 250.0      # control steps per trajectory second (tolerances checked at each)
    start_tolerance: 0.01       # rad (m): a goal's point at time 0 must be this close to the
    #                             joints, else INVALID_GOAL (MoveIt's allowed_start_tolerance)
    path_tolerance: 0.0         # rad (m) per joint while moving, for goals that give none;
    #                             0 = unchecked (the controller's constraints.<joint>.trajectory)
    goal_tolerance: 0.0         # rad (m) per joint at the end; 0 = unchecked (.<joint>.goal)
    stopped_velocity_tolerance: 0.01  # rad/s (m/s): the goal is reached once every joint is slower
    goal_time_s: 0.0            # s after the end to reach the goal tolerance, else
    #                             GOAL_TOLERANCE_VIOLATED; 0 = no limit (constraints.goal_time)
