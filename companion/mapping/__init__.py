"""Mapping and planning: occupancy grid from map points, shortest paths, trajectories."""
