# State of the executor's simulated loopback run of the latest /deposition_trajectory.
uint8 IDLE=0
uint8 RUNNING=1
uint8 DONE=2
uint8 PREEMPTED=3                # a newer trajectory replaced this run before it finished
uint8 state
float64 progress                 # 0-1 of the trajectory's duration
float64 time_from_start_s        # trajectory time reached
float64 duration_s               # trajectory duration
uint32 trajectory_points
uint32 executed_points           # nozzle positions (trajectory points and samples) checked
float64 max_tracking_error_m     # max nozzle (FK) distance to /deposition_path; -1 without a path
string message
