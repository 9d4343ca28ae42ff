"""The thesis's Sec. 3.1.1 semantic baseline: a ResNet-34 encoder and an FCN-like decoder, no object
detection. Built from torchvision's ResNet-34 (random weights, or a local file with ``--weights``:
the thesis's encoder was ImageNet-pretrained).

Decoder, as Sec. 3.1.1 describes it: the encoder's last block (512 channels, 1/32 of the input) is
upsampled to the second block's grid (64 channels, 1/4) and concatenated with it (the skip: stacked
along channels, 576), then three 1x1 transposed convolutions halve the channels (576 -> 288 -> 144
-> 72, each ReLU), a 1x1 convolution gives one score per class, and a bilinear upsampling without
weights returns to the input size. Input (N, 3, H, W) float in 0..1 (normalised inside with the
ImageNet mean and std); output (N, C, H, W) logits.

One departure, said wherever results are written: the thesis trains a softmax over one label per
pixel (Eqs. 3.1-3.3); MOMA's task regions overlap on purpose (carry and use share a handle), so here
each class has its own sigmoid map, trained with per-pixel binary cross-entropy, and a pixel may
carry several classes (``semantic.py`` reads Eq. 3.5 for such maps).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..errors import CheckpointError
from ..io import atomic_path
from ..training.meta import TrainingMeta, meta_from, meta_to_builtins
from .config import FCNConfig

FORMAT = "momaviz-fcn"
LOSS_NOTE = "per-class sigmoid maps with binary cross-entropy (the thesis: softmax, one label per pixel)"
_MEAN = (0.485, 0.456, 0.406)
_STD = (0.229, 0.224, 0.225)


class ResNet34FCN(nn.Module):
    def __init__(self, classes: int) -> None:
        super().__init__()
        from torchvision.models import resnet34

        r = resnet34(weights=None)
        self.stem = nn.Sequential(r.conv1, r.bn1, r.relu, r.maxpool)
        self.layer1, self.layer2, self.layer3, self.layer4 = r.layer1, r.layer2, r.layer3, r.layer4
        chans = (576, 288, 144, 72)
        self.decoder = nn.Sequential(
            *[
                m
                for a, b in zip(chans[:-1], chans[1:], strict=True)
                for m in (nn.ConvTranspose2d(a, b, kernel_size=1), nn.ReLU(inplace=True))
            ]
        )
        self.classifier = nn.Conv2d(72, classes, kernel_size=1)
        self.register_buffer("mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 3, H, W) in 0..1 -> (N, C, H, W) logits."""
        h, w = x.shape[-2:]
        f1 = self.layer1(self.stem((x - self.mean) / self.std))  # (N, 64, H/4, W/4)
        f4 = self.layer4(self.layer3(self.layer2(f1)))  # (N, 512, H/32, W/32)
        up = F.interpolate(f4, size=f1.shape[-2:], mode="bilinear", align_corners=False)
        y = self.classifier(self.decoder(torch.cat([up, f1], 1)))
        return F.interpolate(y, size=(h, w), mode="bilinear", align_corners=False)


def load_encoder_weights(model: ResNet34FCN, path: str | Path) -> int:
    """Copy a local torchvision ResNet-34 state dict (ImageNet classification) into the encoder."""
    from .checkpoint import read_raw

    path = Path(path)
    sd = read_raw(path, "weights file")
    names = {"conv1.": "stem.0.", "bn1.": "stem.1."}
    own, copied = model.state_dict(), {}
    for k, v in sd.items() if isinstance(sd, dict) else []:
        key = next((names[p] + k[len(p) :] for p in names if k.startswith(p)), k)
        if key in own and own[key].shape == v.shape:
            copied[key] = v
    if not copied:
        raise CheckpointError(f"{path}: no tensor fits a ResNet-34 encoder")
    model.load_state_dict(copied, strict=False)
    return len(copied)


def save_fcn(path: str | Path, model: ResNet34FCN, cfg: FCNConfig, meta: TrainingMeta) -> None:
    payload = {"format": FORMAT, "config": {**asdict(cfg), "category": cfg.category.value}, "meta": meta_to_builtins(meta),
               "state_dict": model.state_dict()}  # fmt: skip
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def is_fcn_file(data: Any) -> bool:
    return isinstance(data, dict) and data.get("format") == FORMAT


def fcn_checkpoint(paths: tuple[Path, ...]) -> dict | None:
    """The loaded file when ``paths`` is one ResNet-34 FCN checkpoint (``train --model fcn``)."""
    from .checkpoint import read_raw

    if len(paths) != 1 or not Path(paths[0]).is_file():
        return None
    data = read_raw(Path(paths[0]))
    return data if is_fcn_file(data) else None


def fcn_from(data: dict, path: str | Path) -> tuple[ResNet34FCN, FCNConfig, TrainingMeta]:
    """The model, config and metadata of a loaded ``momaviz-fcn`` checkpoint."""
    try:
        cfg = FCNConfig(**data["config"])
        model = ResNet34FCN(cfg.classes)
        model.load_state_dict(data["state_dict"])
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise CheckpointError(
            f"{path}: not a usable FCN checkpoint ({str(e).splitlines()[0][:120]})"
        ) from None
    return model.eval(), cfg, meta_from(data.get("meta"), str(path))


def fcn_maps(model: ResNet34FCN, cfg: FCNConfig, rgb: np.ndarray, device: str = "cpu") -> np.ndarray:
    """(C, H, W) bool maps of one image (H, W, 3) uint8: the model at its square size, its logits
    resized back to the image bilinearly, each class where its sigmoid is >= 0.5."""
    h, w = rgb.shape[:2]
    x = cv2.resize(rgb, (cfg.size, cfg.size), interpolation=cv2.INTER_AREA)
    t = torch.from_numpy(x).permute(2, 0, 1).float().div_(255)[None].to(device)
    with torch.inference_mode():
        logits = F.interpolate(model(t), size=(h, w), mode="bilinear", align_corners=False)[0]
    return (logits >= 0).cpu().numpy()  # sigmoid(z) >= 0.5 <=> z >= 0
