"""Replaying planned steering through the kinematics with a real integrator, the checks, and the
plan's result.
"""
