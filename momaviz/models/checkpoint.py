"""Checkpoints: weights + a metadata block; loaded with ``torch.load(weights_only=True)`` so a
stranger's file cannot run code. Layout: {"format", "format_version", "config", "meta", "state_dict",
"optimizer" (optional, for --resume)}. ``load_checkpoint`` also reads torchvision Mask R-CNN state
dicts (see ``foreign``)."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import msgspec
import torch
from torch import nn

from .. import __version__
from ..data import taxonomy
from ..data.taxonomy import Category
from ..errors import CheckpointError
from ..io import atomic_path
from ..training.meta import TrainingMeta, meta_from, meta_to_builtins
from . import foreign
from .build import build_model
from .config import ModelConfig, ModelKind

log = logging.getLogger(__name__)
FORMAT = "momaviz-checkpoint"
FORMAT_VERSION = 1


@dataclass
class Checkpoint:
    """A loaded checkpoint. ``meta``: its ``TrainingMeta`` (epochs, batch size, iterations, wall
    time, peak GPU memory, loss history, momaviz version, taxonomy); for a torchvision checkpoint,
    where it came from (``source``, ``builder``) and the numbers saved beside its weights."""

    config: ModelConfig
    meta: TrainingMeta
    state_dict: dict[str, torch.Tensor]
    optimizer: dict | None = None
    extra: dict = field(default_factory=dict)
    path: str = "checkpoint"

    def describe(self) -> str:
        if self.config.builder is not None:
            return f"torchvision {self.config.builder} ({self.config.category})"
        return f"{self.config.kind.value} ({self.config.backbone})"

    def model(self, device: str | torch.device = "cpu") -> nn.Module:
        """The model with these weights, in eval mode on ``device``."""
        m = build_model(self.config)
        own = m.state_dict()
        where = f"{self.path}: checkpoint weights do not fit a {self.describe()} model"
        for k, v in self.state_dict.items():
            if k in own and tuple(own[k].shape) != tuple(v.shape):
                raise CheckpointError(
                    f"{where}: tensor {k} has shape {tuple(v.shape)}, the model needs {tuple(own[k].shape)}"
                )
        missing, unexpected = m.load_state_dict(self.state_dict, strict=False)
        # FrozenBatchNorm2d (fine-tuned from COCO weights) keeps no batch counter; eval ignores it
        missing = [k for k in missing if not k.endswith("num_batches_tracked")]
        if missing or unexpected:
            raise CheckpointError(
                f"{where}: {len(missing)} tensor(s) missing{f' (e.g. {missing[0]})' if missing else ''}, "
                f"{len(unexpected)} unexpected{f' (e.g. {unexpected[0]})' if unexpected else ''}"
            )
        return m.to(device).eval()


def save_checkpoint(
    path: str | Path,
    model: nn.Module,
    config: ModelConfig,
    meta: TrainingMeta,
    optimizer: torch.optim.Optimizer | None = None,
) -> None:
    """Write atomically; ``model`` may be wrapped in DistributedDataParallel."""
    inner = model.module if hasattr(model, "module") else model
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "config": config.to_json(),
        "meta": meta_to_builtins(
            msgspec.structs.replace(meta, momaviz_version=__version__, taxonomy=taxonomy.as_dict())
        ),
        "state_dict": {k: v.detach().cpu() for k, v in inner.state_dict().items()},
    }
    if optimizer is not None:
        payload["optimizer"] = optimizer.state_dict()
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def read_raw(path: Path, what: str = "checkpoint") -> Any:
    """A checkpoint or weights file as stored: every kind momaviz reads (MAD-Net, Mask R-CNN and
    FCN checkpoints, torchvision state dicts, ImageNet encoder weights) is read here, with one set
    of messages (``what``: the file's name in them). ``weights_only``: a stranger's file cannot run
    code."""
    path = Path(path)
    if path.is_dir():
        raise CheckpointError(f"{path}: a folder, not a {what}")
    if not path.is_file():
        raise CheckpointError(f"{path}: {what} not found")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # pickle errors, truncated files, foreign objects refused by weights_only
        first = (str(e).splitlines() or [""])[0][:120]
        raise CheckpointError(f"{path}: not a readable {what} ({type(e).__name__}: {first})") from None


def _momaviz(path: Path, data: dict) -> Checkpoint:
    if data.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {data.get('format_version')}, expected {FORMAT_VERSION}"
        )
    try:
        cfg = ModelConfig.from_json(data["config"])
    except Exception as e:
        raise CheckpointError(f"{path}: bad model config in checkpoint ({e})") from None
    meta = meta_from(data.get("meta"), str(path))
    if meta.taxonomy not in (None, taxonomy.as_dict()):
        raise CheckpointError(f"{path}: checkpoint was trained for other classes ({meta.taxonomy})")
    return Checkpoint(cfg, meta, data["state_dict"], data.get("optimizer"), path=str(path))


def _torchvision(path: Path, data: Any, category: Category | None) -> Checkpoint:
    where = str(path)
    try:
        state, key = foreign.find_state_dict(data, where)
    except CheckpointError as e:
        raise CheckpointError(f"{path}: not a momaviz checkpoint nor a torchvision state dict: "
                              f"{str(e).removeprefix(where + ': ')}") from None  # fmt: skip
    if not foreign.is_torchvision_maskrcnn(state):
        raise CheckpointError(
            f"{path}: not a momaviz checkpoint (no format '{FORMAT}') nor a torchvision Mask R-CNN "
            f"state dict (no {foreign.CLS_SCORE}; found {len(state)} tensors, e.g. {next(iter(state))})"
        )
    builder = foreign.torchvision_variant(state, where)
    cat = foreign.category_of(state, where, category)
    cfg = ModelConfig(
        kind=ModelKind.MASKRCNN,
        backbone="resnet50",
        category=cat,
        min_size=foreign.THESIS_MIN_SIZE,
        max_size=foreign.THESIS_MAX_SIZE,
        norm="batch",
        builder=builder,
    )
    meta = TrainingMeta(source="torchvision", builder=builder, state_dict_key=key,
                        saved_beside=foreign.training_state(data, key))  # fmt: skip
    return Checkpoint(cfg, meta, state, path=str(path))


def load_checkpoint(
    path: str | Path,
    expect: ModelConfig | None = None,
    category: Category | None = None,
    min_size: int | None = None,
    max_size: int | None = None,
) -> Checkpoint:
    """Read a momaviz checkpoint or a torchvision Mask R-CNN state dict (no code runs).

    With ``expect``, its kind/category/backbone must match; ``category`` names (or confirms) the
    category a torchvision checkpoint was trained for and must be one the checkpoint covers;
    ``min_size``/``max_size`` replace the input sizes it was made with (a torchvision checkpoint's
    default: the thesis's 800/1344)."""
    path = Path(path)
    data = read_raw(path)
    if isinstance(data, dict) and data.get("format") == FORMAT:
        ck = _momaviz(path, data)
        if category is not None and category not in ck.config.categories:
            raise CheckpointError(
                f"{path}: a {ck.describe()} checkpoint for {', '.join(c.value for c in ck.config.categories)}, "
                f"not {category.value}"
            )
    else:
        ck = _torchvision(path, data, category)
    if expect is not None:
        for key in ("kind", "category", "backbone"):
            if getattr(expect, key) != getattr(ck.config, key):
                raise CheckpointError(
                    f"{path}: checkpoint is a {key} {getattr(ck.config, key)!s}, expected {getattr(expect, key)!s}"
                )
    sizes = {k: v for k, v in (("min_size", min_size), ("max_size", max_size)) if v is not None}
    if sizes:
        ck.config = replace(ck.config, **sizes)
    log.info("%s: %s checkpoint, %s iterations", path, ck.describe(), ck.meta.iterations)
    return ck
