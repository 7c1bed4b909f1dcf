# Figures of one plan, in SI units. The complete summary (the CLI's summary.json) is summary_json.
uint32 path_points             # poses in the Path
uint32 layers                  # layers joined into the one path
float64 path_length_m          # length of the depositing moves
uint32 travel_moves            # moves that do not deposit (0 for one continuous path)
uint32 trajectory_points       # points in the JointTrajectory
float64 duration_s             # duration of the timed joint trajectory
float64 planning_time_s        # wall time the node spent planning
string output_directory        # where the node wrote summary.json and the CSV files
string summary_json            # the full summary as JSON text
