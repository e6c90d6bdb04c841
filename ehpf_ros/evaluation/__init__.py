"""Evaluation: shortest path for the disk, recording, report, experiment, baseline planner."""
