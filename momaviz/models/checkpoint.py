"""Checkpoints: weights + a metadata block; loaded with ``torch.load(weights_only=True)`` so a
stranger's file cannot run code. Layout: {"format", "format_version", "config", "meta", "state_dict",
"optimizer" (optional, for --resume)}."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from .. import __version__, taxonomy
from ..errors import CheckpointError
from ..io import atomic_path
from .build import build_model
from .config import ModelConfig

log = logging.getLogger(__name__)
FORMAT = "momaviz-checkpoint"
FORMAT_VERSION = 1


@dataclass
class Checkpoint:
    """A loaded checkpoint. ``meta``: training metadata (epochs, batch size, iterations, wall time s,
    peak GPU memory bytes or None, loss history, momaviz version, taxonomy)."""

    config: ModelConfig
    meta: dict[str, Any]
    state_dict: dict[str, torch.Tensor]
    optimizer: dict | None = None
    extra: dict = field(default_factory=dict)

    def model(self, device: str | torch.device = "cpu") -> nn.Module:
        """The model with these weights, in eval mode on ``device``."""
        m = build_model(self.config)
        try:
            m.load_state_dict(self.state_dict)
        except RuntimeError as e:
            first = str(e).splitlines()[0] if str(e) else "state dict does not fit"
            raise CheckpointError(
                f"checkpoint weights do not fit a {self.config.kind.value} "
                f"({self.config.backbone}) model: {first}"
            ) from None
        return m.to(device).eval()


def save_checkpoint(
    path: str | Path,
    model: nn.Module,
    config: ModelConfig,
    meta: dict[str, Any],
    optimizer: torch.optim.Optimizer | None = None,
) -> None:
    """Write atomically; ``model`` may be wrapped in DistributedDataParallel."""
    inner = model.module if hasattr(model, "module") else model
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "config": config.to_json(),
        "meta": {"momaviz_version": __version__, "taxonomy": taxonomy.as_dict(), **meta},
        "state_dict": {k: v.detach().cpu() for k, v in inner.state_dict().items()},
    }
    if optimizer is not None:
        payload["optimizer"] = optimizer.state_dict()
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def load_checkpoint(path: str | Path, expect: ModelConfig | None = None) -> Checkpoint:
    """Read a checkpoint (no code runs); with ``expect``, its kind/category/backbone must match."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # pickle errors, truncated files, foreign objects refused by weights_only
        raise CheckpointError(
            f"{path}: not a readable checkpoint ({type(e).__name__}: {str(e).splitlines()[0][:120]})"
        ) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a momaviz checkpoint (no format '{FORMAT}')")
    if data.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {data.get('format_version')}, expected {FORMAT_VERSION}"
        )
    try:
        cfg = ModelConfig.from_json(data["config"])
    except Exception as e:
        raise CheckpointError(f"{path}: bad model config in checkpoint ({e})") from None
    meta = data.get("meta", {})
    if meta.get("taxonomy") not in (None, taxonomy.as_dict()):
        raise CheckpointError(f"{path}: checkpoint was trained for other classes ({meta.get('taxonomy')})")
    if expect is not None:
        for key in ("kind", "category", "backbone"):
            if getattr(expect, key) != getattr(cfg, key):
                raise CheckpointError(
                    f"{path}: checkpoint is a {key} {getattr(cfg, key)!s}, expected {getattr(expect, key)!s}"
                )
    log.info("%s: %s checkpoint (%s), %s iterations", path, cfg.kind, cfg.backbone, meta.get("iterations"))
    return Checkpoint(cfg, meta, data["state_dict"], data.get("optimizer"))
