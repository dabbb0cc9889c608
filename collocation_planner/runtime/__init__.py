"""What the nodes hold at run time, as plain Python: planner inputs, the plan gate, receding
horizon, the simulated world and the simulator's rules (streams, clock, reports).
"""
