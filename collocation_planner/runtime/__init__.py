"""What the nodes hold at run time, as plain Python: planner inputs, the plan gate, receding
horizon, the simulated world.
"""
