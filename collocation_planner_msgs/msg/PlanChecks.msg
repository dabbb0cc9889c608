# Simulation checks of a plan: the planned steering replayed through the kinematics.
bool goal_reached                 # every vehicle ends inside the goal circle
float64 min_obstacle_clearance    # [m] smallest distance to any obstacle edge (NaN: no obstacles)
float64 min_separation            # [m] smallest distance between two vehicles where enforced (NaN: none)
float64 max_plan_deviation        # [m] largest distance between simulated and planned positions
