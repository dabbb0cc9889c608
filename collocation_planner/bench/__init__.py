"""Benchmarks: the speed benchmark (:mod:`.bench`) and the generated-world corpus
(:mod:`.corpus`), both run as ``python -m collocation_planner bench``."""
