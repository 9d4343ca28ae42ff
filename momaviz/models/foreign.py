"""torchvision Mask R-CNN checkpoints that momaviz did not write.

A user's ``torch.save(model.state_dict(), path)`` of ``maskrcnn_resnet50_fpn`` or
``maskrcnn_resnet50_fpn_v2``, bare or under a common key (``model``, ``state_dict``, ...) with other
training state beside it, possibly saved from DistributedDataParallel (``module.`` prefixes). The
variant is read from the key names, the category from the box predictor's class count (background
included: 5 objects, 8 grasp types, 4 task regions). Nothing here runs code from the file: the caller
has already read it with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

from typing import Any

import torch

from ..data.taxonomy import CLASSES, Category
from ..errors import CheckpointError
from .config import TORCHVISION_BUILDERS

# where training scripts keep the weights beside optimizer state, epochs, ...
STATE_KEYS = ("model", "state_dict", "model_state_dict", "model_state", "net", "weights")
CLS_SCORE = "roi_heads.box_predictor.cls_score.weight"
MASK_LOGITS = "roi_heads.mask_predictor.mask_fcn_logits.weight"
# a key only each variant has: v1's two-layer MLP box head, v2's conv box head
_VARIANT_KEYS = dict(
    zip(("roi_heads.box_head.fc6.weight", "roi_heads.box_head.0.0.weight"), TORCHVISION_BUILDERS, strict=True)
)
THESIS_MIN_SIZE, THESIS_MAX_SIZE = 800, 1344


def _is_state_dict(d: Any) -> bool:
    return isinstance(d, dict) and bool(d) and all(isinstance(v, torch.Tensor) for v in d.values())


def find_state_dict(data: Any, where: str) -> tuple[dict[str, torch.Tensor], str | None]:
    """The tensors of ``data`` (a bare state dict or one under a ``STATE_KEYS`` key) and the key
    they were under; ``module.`` prefixes (DistributedDataParallel) are dropped."""
    key = None
    if isinstance(data, dict) and not _is_state_dict(data):
        key = next((k for k in STATE_KEYS if _is_state_dict(data.get(k))), None)
        if key is None:
            found = ", ".join(sorted(str(k) for k in data)[:8]) if data else "an empty dict"
            raise CheckpointError(
                f"{where}: no state dict found: expected tensors, bare or under one of "
                f"{', '.join(STATE_KEYS)}; found keys {found}"
            )
        data = data[key]
    if not _is_state_dict(data):
        raise CheckpointError(
            f"{where}: no state dict found (a {type(data).__name__}, expected a dict of tensors)"
        )
    if all(k.startswith("module.") for k in data):
        data = {k[len("module.") :]: v for k, v in data.items()}
    return data, key


def is_torchvision_maskrcnn(state: dict[str, torch.Tensor]) -> bool:
    return CLS_SCORE in state


def torchvision_variant(state: dict[str, torch.Tensor], where: str) -> str:
    """``maskrcnn_resnet50_fpn`` or ``_v2``, from the box head's key names."""
    for key, builder in _VARIANT_KEYS.items():
        if key in state:
            if MASK_LOGITS not in state:
                raise CheckpointError(
                    f"{where}: a Faster R-CNN state dict (no {MASK_LOGITS}): momaviz scores masks too, "
                    "expected a Mask R-CNN"
                )
            return builder
    raise CheckpointError(
        f"{where}: not a torchvision maskrcnn_resnet50_fpn or _v2 state dict (expected "
        f"{' or '.join(_VARIANT_KEYS)}; found {len(state)} tensors, e.g. {next(iter(state))})"
    )


def category_of(state: dict[str, torch.Tensor], where: str, category: Category | None = None) -> Category:
    """The category whose class count (+ background) is the box predictor's row count."""
    rows = int(state[CLS_SCORE].shape[0])
    fits = [c for c in Category if len(CLASSES[c]) + 1 == rows]
    expected = ", ".join(f"{len(CLASSES[c]) + 1} ({c.value})" for c in Category)
    if category is not None:
        if len(CLASSES[category]) + 1 != rows:
            raise CheckpointError(
                f"{where}: the box predictor has {rows} classes (background included); "
                f"{category.value} needs {len(CLASSES[category]) + 1}"
            )
        return category
    if len(fits) != 1:
        raise CheckpointError(
            f"{where}: the box predictor has {rows} classes (background included), expected {expected}"
            + ("; say which with --category" if fits else "")
        )
    return fits[0]


def training_state(data: Any, key: str | None) -> dict[str, Any]:
    """Plain numbers and strings saved beside the weights (epoch, iteration, ...), for the record."""
    if key is None or not isinstance(data, dict):
        return {}
    return {
        str(k): v
        for k, v in data.items()
        if k != key and isinstance(v, int | float | str) and not isinstance(v, bool)
    }
