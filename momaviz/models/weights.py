"""Loading local torchvision / COCO Mask R-CNN weights into momaviz models (never downloads)."""

from __future__ import annotations

import logging
from pathlib import Path

import torch
from torch import nn

from ..errors import CheckpointError
from .config import ModelConfig, ModelKind
from .foreign import find_state_dict

log = logging.getLogger(__name__)
# class-specific layers that never transfer between taxonomies
_SKIP = ("roi_heads.box_predictor.", "roi_heads.mask_predictor.mask_fcn_logits.")


def load_pretrained(model: nn.Module, cfg: ModelConfig, path: str | Path) -> int:
    """Copy backbone, FPN, RPN and the class-agnostic head layers from a Mask R-CNN state dict file
    (a torchvision ``.pth``, bare or under ``model``/``state_dict``/...); returns the tensors copied."""
    from .checkpoint import read_raw

    path = Path(path)
    data = read_raw(path, "weights file")
    data, _ = find_state_dict(data, str(path))
    own = model.state_dict()
    mapped: dict[str, torch.Tensor] = {}
    for k, v in data.items():
        if not isinstance(v, torch.Tensor) or k.startswith(_SKIP):
            continue
        targets = [k]
        if cfg.kind is ModelKind.MADNET and k.startswith("roi_heads."):
            targets = [f"heads.{c.value}.{k[len('roi_heads.') :]}" for c in cfg.categories]
        for t in targets:
            if t in own:
                if own[t].shape != v.shape:
                    raise CheckpointError(
                        f"{path}: tensor {k} has shape {tuple(v.shape)}, the model needs "
                        f"{tuple(own[t].shape)} (other backbone or profile?)"
                    )
                mapped[t] = v
    if not mapped:
        raise CheckpointError(f"{path}: no tensor fits this {cfg.kind.value} ({cfg.backbone}) model")
    model.load_state_dict(mapped, strict=False)
    log.info("loaded %d tensors from %s", len(mapped), path)
    return len(mapped)
