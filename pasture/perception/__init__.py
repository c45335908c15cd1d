"""Perception: point clouds of a pasture back to heightmaps (ground plane, heights above it,
rasterising, filling and filtering), as a real flight's cloud would be processed."""
