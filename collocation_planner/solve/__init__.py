"""Solving a scenario: the planner, its stages (screening, refinement, verification) and the
solver process.
"""
