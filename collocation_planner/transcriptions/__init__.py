"""Collocation methods: the NLP's layout, constraints and meshes, and one transcription per
method.
"""
