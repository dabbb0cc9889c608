"""Hermite-Simpson collocation: cubic states, linear controls, the defect at each interval
midpoint.
"""
