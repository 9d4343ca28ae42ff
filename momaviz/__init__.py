"""momaviz: make, check, evaluate and show multi-grasp affordance detection (MOMA / MAD-Net)."""

__version__ = "0.1.0"
