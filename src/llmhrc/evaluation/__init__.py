"""Evaluations run in simulation: perception (this issue) and, later, the paper's task suite."""
