"""Persistent storage of runs, trajectories and feedback (arrives with the teaching-service issue)."""
