"""Benchmarks: speed, NLP cache, fleets, far goals, corpora of generated worlds, and baselines."""
