"""Initial guesses: shortest routes around obstacles, single-vehicle guesses, the prioritised
fleet guess, the watched pairs.
"""
