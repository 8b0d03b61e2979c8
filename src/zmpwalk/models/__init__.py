"""Optimal control problems of the seed paper and of the walking planner."""
