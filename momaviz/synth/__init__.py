"""MOMA synthetic dataset generation: procedural foregrounds and backgrounds, compositing, splits."""
