"""MAD-Net and per-category Mask R-CNN on torchvision parts, and their checkpoints."""

from .build import BACKBONES, ModelConfig, ModelKind, build_model
from .checkpoint import Checkpoint, load_checkpoint, save_checkpoint

__all__ = [
    "BACKBONES",
    "Checkpoint",
    "ModelConfig",
    "ModelKind",
    "build_model",
    "load_checkpoint",
    "save_checkpoint",
]
