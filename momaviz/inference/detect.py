"""Detection on a user's own images or videos, no dataset needed (the prosthetic-hand use of the
thesis): every frame through the checkpoints' heads, each detected object with its grasp menu.
Returns data frame by frame; ``record.record_detections`` draws it."""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import msgspec
import numpy as np
import torch

from ..analysis.document import MenuObject
from ..analysis.menus import grasp_menu
from ..data import upright
from ..data.taxonomy import Category
from ..errors import DatasetError, UsageError
from ..predictions.detections import Result, rle_for_pycocotools
from ..scoring.protocol import THESIS_SCORE
from .predict import load_checkpoints, results_of, set_score_threshold

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".webp")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")


@dataclass(frozen=True, eq=False)
class Frame:
    """One picture: ``name`` (file, or file#frame for a video), ``rgb`` (H, W, 3) uint8, and the
    bytes to show (a JPEG or PNG file as it is, else a JPEG encoded here; the viewer reads which
    from the bytes)."""

    name: str
    rgb: np.ndarray
    encoded: bytes


@dataclass(frozen=True, eq=False)
class FrameDetections:
    """A frame's detections at the score threshold, per category (COCO results, 1-based classes),
    and its objects' grasp menus (each with its detection's box)."""

    frame: Frame
    results: dict[Category, list[Result]]
    menus: list[MenuObject]


def list_sources(paths: Sequence[str | Path]) -> list[Path]:
    """Image and video files of ``paths`` (folders expanded, sorted by name; files as given)."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES + VIDEO_SUFFIXES)
            if not found:
                raise UsageError(
                    f"{p}: no image or video files ({', '.join(IMAGE_SUFFIXES + VIDEO_SUFFIXES)})"
                )
            out += found
        elif p.is_file():
            if p.suffix.lower() not in IMAGE_SUFFIXES + VIDEO_SUFFIXES:
                raise UsageError(f"{p}: not an image or video file")
            out.append(p)
        else:
            raise UsageError(f"{p}: no such file or folder")
    return out


def _jpeg(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90])
    return buf.tobytes()


def iter_frames(paths: Sequence[Path], every: int = 1) -> Iterator[Frame]:
    """The frames of image files (one each) and videos (every ``every``-th frame)."""
    if every < 1:
        raise UsageError(f"--every must be >= 1, got {every}")
    for p in paths:
        if p.suffix.lower() in VIDEO_SUFFIXES:
            cap = cv2.VideoCapture(str(p))
            if not cap.isOpened():
                raise DatasetError(f"{p}: video cannot be read")
            i = 0
            try:
                while True:
                    ok, bgr = cap.read()
                    if not ok:
                        break
                    if i % every == 0:
                        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
                        yield Frame(f"{p.name}#{i}", rgb, _jpeg(rgb))
                    i += 1
            finally:
                cap.release()
            if i == 0:
                raise DatasetError(f"{p}: video has no frames that can be read")
            continue
        raw = p.read_bytes()
        rgb = upright.decode_rgb(raw, p)  # upright: EXIF orientation applied, as the boxes will be
        shown = upright.display_bytes(raw, p) if p.suffix.lower() in (".jpg", ".jpeg", ".png") else _jpeg(rgb)
        yield Frame(p.name, rgb, shown)


def frame_menus(results: dict[Category, list[Result]], max_grasps: int = 8) -> list[MenuObject]:
    """Grasp menus of a frame's detected objects (a head without results gives empty menus)."""

    def triples(c: Category) -> list[tuple[int, float, dict]]:
        return [
            (r.category_id - 1, r.score, rle_for_pycocotools(r.segmentation))
            for r in results.get(c, [])
            if r.segmentation is not None
        ]

    objs = [r for r in results.get(Category.OBJECTS, []) if r.segmentation is not None]
    menus = grasp_menu(
        triples(Category.OBJECTS), triples(Category.GRASP_TYPES), triples(Category.TASK_REGIONS), max_grasps
    )
    return [
        msgspec.structs.replace(m, bbox_xywh=list(r.bbox or [0, 0, 0, 0]))
        for (m, _), r in zip(menus, objs, strict=True)
    ]


def detect(
    paths: Sequence[str | Path],
    checkpoints: Sequence[str | Path],
    score_threshold: float = THESIS_SCORE,
    device: str = "cpu",
    every: int = 1,
    min_size: int | None = None,
    max_size: int | None = None,
) -> Iterator[FrameDetections]:
    """Run every checkpoint on every frame of ``paths``: one ``FrameDetections`` per frame, lazily.
    The paths are checked and the models loaded before this returns (a bad input fails first).
    The menus need the objects head (a MAD-Net, or an objects checkpoint beside the others)."""
    sources = list_sources(paths)  # refuse a bad path before loading any model
    loaded = load_checkpoints(checkpoints, None, min_size, max_size)
    models = []
    for path, ck, cats in loaded:
        model = ck.model(device)
        set_score_threshold(model, score_threshold)
        models.append((ck, cats, model))
        log.info("%s: %s on %s", path, ck.describe(), device)
    return _run(sources, models, every, device)


def _run(sources: list[Path], models: list, every: int, device: str) -> Iterator[FrameDetections]:
    with torch.inference_mode():
        for k, frame in enumerate(iter_frames(sources, every)):
            x = torch.from_numpy(frame.rgb).permute(2, 0, 1).float().div_(255).to(device)
            results: dict[Category, list[Result]] = {}
            for ck, cats, model in models:
                for c, res in results_of(ck, k, model([x])[0]).items():
                    if c in cats:
                        results[c] = res
            yield FrameDetections(frame, results, frame_menus(results))
