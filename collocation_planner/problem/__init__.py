"""The planning problem as data: the scenario, its parameters, the kinematics, the packing bound,
the method choice.
"""
