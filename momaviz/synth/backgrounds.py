"""Background images: a procedural generator with three disjoint pools, or a user's folder."""

from __future__ import annotations

import functools
from enum import StrEnum
from pathlib import Path

import cv2
import numpy as np

from ..data import upright
from ..errors import DatasetError, UsageError
from .library import stable_seed


class Pool(StrEnum):
    """Background pools of Table 3.4: train (Train-S), B1 (Val-S1, Val-S2), B2 (Test-S, Test-I)."""

    TRAIN = "train"
    B1 = "b1"
    B2 = "b2"


POOL_SIZE = {Pool.TRAIN: 100, Pool.B1: 50, Pool.B2: 50}


def _noise(rng: np.random.Generator, w: int, h: int, cells: int) -> np.ndarray:
    small = rng.random((max(cells * h // max(w, 1), 1), cells), dtype=np.float32)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)


def procedural(
    seed: int, pool: Pool, index: int, width: int, height: int, base: tuple[int, int] | None = None
) -> np.ndarray:
    """Background ``index`` of ``pool`` as (height, width, 3) uint8 RGB.

    Drawn once at ``base`` size (default: half the output) and cached per process, then resized."""
    base = base or (max(width // 2, 8), max(height // 2, 8))
    img = _procedural_base(seed, pool, index, base[0], base[1])
    return cv2.resize(img, (width, height), interpolation=cv2.INTER_LINEAR)


@functools.lru_cache(maxsize=256)
def _procedural_base(seed: int, pool: Pool, index: int, w: int, h: int) -> np.ndarray:
    r = np.random.default_rng(stable_seed(seed, "background", pool.value, index))
    style = r.integers(0, 4)
    c0, c1 = r.uniform(30, 230, 3), r.uniform(30, 230, 3)
    grad = cv2.resize(
        np.array([[c0, c1], [c1 * 0.8, c0 * 0.9]], np.float32), (w, h), interpolation=cv2.INTER_LINEAR
    )
    img = grad * (0.75 + 0.5 * _noise(r, w, h, 6))[..., None]
    if style == 1:  # planks / tiles
        n = int(r.integers(4, 12))
        period = max(h // n, 2)
        rows = (np.arange(h) // period) % 2
        img *= (0.85 + 0.15 * rows)[:, None, None]
        grain = np.sin(
            np.arange(w, dtype=np.float32)[None, :] * r.uniform(0.05, 0.2) + 8 * _noise(r, w, h, 12)
        )
        img += 12 * grain[..., None]
        img[::period] *= 0.6
    elif style == 2:  # clutter: soft coloured shapes (out-of-focus scene)
        for _ in range(int(r.integers(8, 25))):
            col = tuple(float(v) for v in r.uniform(20, 240, 3))
            x, y = int(r.integers(0, w)), int(r.integers(0, h))
            s = int(r.integers(max(w // 30, 2), max(w // 6, 3)))
            if r.random() < 0.5:
                cv2.circle(img, (x, y), s, col, -1, cv2.LINE_AA)
            else:
                cv2.rectangle(img, (x, y), (x + s, y + int(s * r.uniform(0.3, 2))), col, -1, cv2.LINE_AA)
        img = cv2.GaussianBlur(img, (0, 0), max(w / 300, 0.8))
    elif style == 3:  # checker / cloth
        k = int(r.integers(8, 40))
        yy, xx = np.mgrid[0:h, 0:w]
        chk = ((xx // max(w // k, 1) + yy // max(w // k, 1)) % 2).astype(np.float32)
        img *= (0.8 + 0.2 * chk)[..., None]
    img += r.normal(0, 4, (h // 4 + 1, w // 4 + 1, 1)).astype(np.float32).repeat(4, 0).repeat(4, 1)[:h, :w]
    img = np.clip(img, 0, 255).astype(np.uint8)
    img.setflags(write=False)
    return img


IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")


def folder_pools(directory: Path) -> dict[Pool, list[Path]]:
    """A user's backgrounds: ``DIR/train``, ``DIR/b1``, ``DIR/b2`` subfolders, or a flat folder split
    by sorted file name into halves/quarters (train 50 %, B1 25 %, B2 25 %)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise UsageError(f"{directory}: backgrounds folder not found")

    def images(d: Path) -> list[Path]:
        return sorted(p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)

    if all((directory / p.value).is_dir() for p in Pool):
        pools = {p: images(directory / p.value) for p in Pool}
    else:
        files = images(directory)
        n = len(files)
        a, b = n // 2, n // 2 + n // 4
        pools = {Pool.TRAIN: files[:a], Pool.B1: files[a:b], Pool.B2: files[b:]}
    for p, files in pools.items():
        if not files:
            raise UsageError(
                f"{directory}: no background images for pool {p.value} (need at least 4 images, or train/ b1/ b2/)"
            )
    return pools


def load_background(path: Path, width: int, height: int) -> np.ndarray:
    try:
        rgb = upright.read_rgb(path)  # a photo upright, as its EXIF orientation shows it
    except DatasetError:
        raise UsageError(f"{path}: background image cannot be read") from None
    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
