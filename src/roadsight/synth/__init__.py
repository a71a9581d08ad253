"""The procedural driving world: renders through a pinhole camera and writes the real formats."""
