"""The problem a plan solves: scenarios, their parameters and generated worlds."""
