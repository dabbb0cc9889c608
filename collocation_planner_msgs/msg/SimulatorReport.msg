# The simulator's report when a replay ends: the typed twin of ~/report (std_msgs/String
# JSON), on ~/replay_report, latched, with the same fields (NaN where the JSON has null).
std_msgs/Header header
float64 time                      # [s] simulated mission time
string[] replaying                # vehicles still replaying
float64 arrival_spread            # [s] between the first and last arrival; NaN if unknown
float64 goal_x                    # [m]
float64 goal_y                    # [m]
float64 goal_radius               # [m]
bool all_inside_goal
float64 min_obstacle_clearance    # [m] worst over the vehicles; NaN if none measured
float64 min_separation            # [m]
float64 max_plan_deviation        # [m]
VehicleReport[] vehicles          # every vehicle with a finished replay
