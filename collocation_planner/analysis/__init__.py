"""Figures and studies of plans."""
