# One vehicle's last finished replay in a SimulatorReport (the JSON report's "vehicles" entry).
string name
float64 command_stamp             # [s] header stamp of the steering stream replayed
geometry_msgs/Pose2D start_pose   # [m, m, rad]
geometry_msgs/Pose2D final_pose   # [m, m, rad]
bool inside_goal
float64 goal_distance             # [m] from the final pose to the goal centre
float64 min_obstacle_clearance    # [m] over the mission; NaN without obstacles
float64 min_separation            # [m] over the mission; NaN alone
float64 max_plan_deviation        # [m] from its plan; NaN until the plan was heard
bool plan_matched                 # the replay's plan was heard (deviation measured)
float64 duration                  # [s] of the replay
uint32 samples
float64 arrival_time              # [s] first inside the goal; NaN if never
uint32 replans                    # streams that replaced one during the mission
