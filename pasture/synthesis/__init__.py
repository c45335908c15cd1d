"""Synthesis: the paper's dynamic Gaussian mixture turns a height history into daily heightmaps."""
