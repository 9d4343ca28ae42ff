"""MAD-Net and per-category Mask R-CNN on torchvision parts, and their checkpoints."""

from .build import build_model
from .checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from .config import BACKBONES, ModelConfig, ModelKind

__all__ = [
    "BACKBONES",
    "Checkpoint",
    "ModelConfig",
    "ModelKind",
    "build_model",
    "load_checkpoint",
    "save_checkpoint",
]
