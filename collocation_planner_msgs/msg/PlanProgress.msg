# One Ipopt iteration (or a stage start) of a running plan: the typed twin of the planner's
# ~/progress (std_msgs/String JSON), on ~/plan_progress, with the same fields.
std_msgs/Header header
uint8 stage                       # collocation_planner_msgs/action/PlanPaths Feedback STAGE_*
string stage_name                 # route_search, coarse_screening, fine_solve, verification
string candidate                  # initial guess being solved: route, straight, warm
uint32 iteration                  # Ipopt iteration within this solve
float64 objective
float64 infeasibility             # largest constraint violation
float64 elapsed_s                 # [s] since the plan began
string[] vehicle_names
uint32[] poses_received           # poses heard so far, per vehicle_names entry
