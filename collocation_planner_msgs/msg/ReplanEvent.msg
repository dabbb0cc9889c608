# One receding-horizon replan: the typed twin of the planner's ~/replan (std_msgs/String
# JSON), on ~/replan_events, with the same fields.
std_msgs/Header header
bool success
string status                     # the plan's status word
float64 latency_s                 # [s] from the replan timer's tick to the new streams out
float64 call_s                    # [s] the whole plan call, paths and markers included
float64 plan_time_s               # [s] where the fleet was along the followed plan
float64 ahead_s                   # [s] of plan time the starts were predicted ahead
bool warm_start
float64 final_time                # [s] of the new plan; NaN without one
uint32 iterations                 # Ipopt iterations of the replan
