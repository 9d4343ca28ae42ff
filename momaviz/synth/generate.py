"""Split assembly: presets (Table 3.3 spec groups), Table 3.4 split semantics, parallel generation."""

from __future__ import annotations

import logging
import multiprocessing as mp
import signal
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path

import cv2
import msgspec
import numpy as np

from .. import __version__
from ..data import taxonomy
from ..data.dataset import (
    FORMAT_VERSION,
    MANIFEST,
    ImageRecord,
    Instance,
)
from ..data.labels import write_split_annotations, write_yolo_labels
from ..data.split_stats import SplitStatistics, split_statistics
from ..data.taxonomy import CATEGORIES, CLASSES, Category, Split
from ..errors import UsageError
from ..io import atomic_dir, write_json_atomic
from .backgrounds import POOL_SIZE, Pool, folder_pools, load_background, procedural
from .compose import Placement, composite, scaled_size
from .library import PART_TABLE, stable_seed
from .sources import BuiltinSource, FolderSource, ForegroundSource

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SpecGroup:
    """One column of Table 3.3."""

    objects: tuple[int, int]
    scale: tuple[float, float]
    sizes: tuple[tuple[int, int], ...]  # (width, height) choices


SPEC_GROUPS = (
    SpecGroup((5, 10), (0.5, 1.0), ((1920, 1080),)),
    SpecGroup((5, 10), (0.25, 1.0), ((1920, 960),)),
    SpecGroup((2, 5), (0.25, 0.5), ((960, 540),)),
    SpecGroup((1, 3), (0.2, 0.3), ((480, 540), (540, 480))),
)


class Preset(StrEnum):
    FULL = "full"
    MINI = "mini"


@dataclass(frozen=True)
class PresetSpec:
    resolution: float  # output sizes are multiplied by this
    train_counts: tuple[int, int, int, int]  # images per spec group in Train-S
    eval_counts: tuple[int, int, int, int]  # images per spec group in each val/test split
    object_resolution: float | None = None  # foregrounds are multiplied by this (None: resolution)
    objects: tuple[tuple[int, int], ...] | None = None  # objects per image per spec group (None: Table 3.3)


# The mini preset keeps instance sizes nearer the thesis's: its canvases are a quarter of the
# thesis's sizes, but its objects are at half size (4x the area they would have at a quarter) and
# half as many per image, so a quarter-size canvas still holds objects that are not tiny
# (docs/datasets.md, "The mini preset"). --resolution R puts canvases and objects at R (the thesis's ratio).
PRESETS = {
    Preset.FULL: PresetSpec(1.0, (2500, 2500, 2500, 2500), (1250, 0, 625, 625)),
    Preset.MINI: PresetSpec(0.25, (40, 40, 40, 40), (20, 0, 10, 10), 0.5, ((3, 5), (3, 5), (1, 3), (1, 2))),
}

MAX_ATTEMPTS = 20
SPLIT_POOL = {
    Split.TRAIN_S: Pool.TRAIN,
    Split.VAL_S1: Pool.B1,
    Split.VAL_S2: Pool.B1,
    Split.TEST_S: Pool.B2,
    Split.TEST_I: Pool.B2,
}


@dataclass(frozen=True)
class SynthConfig:
    preset: Preset = Preset.MINI
    scale: float = 1.0  # multiplies image counts
    seed: int = 0
    splits: tuple[Split, ...] = taxonomy.SPLITS
    min_visible: float = 0.25
    jpeg_quality: int = 90
    foregrounds: str | None = None  # folder, or None for the built-in library
    backgrounds: str | None = None  # folder, or None for the procedural generator
    resolution: float | None = None  # override the preset's (canvases and objects)
    object_resolution: float | None = None  # override the objects' only
    size: tuple[int, int] | None = None  # every image this (width, height), whatever its spec group
    workers: int = 1
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.scale <= 0:
            raise UsageError(f"--scale must be positive, got {self.scale}")
        if not 0 <= self.min_visible <= 1:
            raise UsageError(f"--min-visible must be in [0, 1], got {self.min_visible}")
        if not 1 <= self.jpeg_quality <= 100:
            raise UsageError(f"--jpeg-quality must be in 1..100, got {self.jpeg_quality}")
        if self.size is not None and (len(self.size) != 2 or min(self.size) < 16):
            raise UsageError(f"--size must be WIDTHxHEIGHT of at least 16x16, got {self.size}")
        if self.workers < 1:
            raise UsageError(f"--workers must be at least 1, got {self.workers}")
        for name in ("resolution", "object_resolution"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise UsageError(f"--{name.replace('_', '-')} must be positive, got {v}")

    @property
    def res(self) -> float:
        """The canvases' share of the thesis's image sizes."""
        return self.resolution if self.resolution is not None else PRESETS[self.preset].resolution

    @property
    def object_res(self) -> float:
        """The foregrounds' share of their thesis size."""
        if self.object_resolution is not None:
            return self.object_resolution
        spec = PRESETS[self.preset]
        if self.resolution is not None or spec.object_resolution is None:
            return self.res
        return spec.object_resolution

    def objects(self, group: int) -> tuple[int, int]:
        """(fewest, most) objects per image in spec ``group``: Table 3.3's with ``--resolution`` alone
        (the thesis's proportions), else the preset's."""
        spec = PRESETS[self.preset].objects
        thesis = self.resolution is not None and self.object_resolution is None
        return spec[group] if spec is not None and not thesis else SPEC_GROUPS[group].objects

    def plan(self, split: Split) -> list[int]:
        """Images per spec group for ``split``."""
        p = PRESETS[self.preset]
        base = p.train_counts if split is Split.TRAIN_S else p.eval_counts
        return [int(round(n * self.scale)) for n in base]


# --------------------------------------------------------------------- per-process generator state

_STATE: dict = {}


def _init_pool_worker(cfg: SynthConfig, out_dir: str) -> None:
    """A pool process: Ctrl+C reaches the whole process group, and the parent alone answers it (it
    ends the pool and removes the partial folder); a worker's own traceback would only be noise."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init_worker(cfg, out_dir)


def _init_worker(cfg: SynthConfig, out_dir: str) -> None:
    cv2.setNumThreads(1)
    src: ForegroundSource
    if cfg.foregrounds:
        src = FolderSource(Path(cfg.foregrounds), resolution=cfg.object_res)
    else:
        src = BuiltinSource(cfg.seed, cfg.object_res)
    _STATE.update(
        cfg=cfg,
        src=src,
        out=Path(out_dir),
        bgs=folder_pools(Path(cfg.backgrounds)) if cfg.backgrounds else None,
        cands={},
    )


def _candidates(split: Split) -> dict[int, list]:
    cands = _STATE["cands"]
    if split not in cands:
        cands[split] = _STATE["src"].candidates(split)
        missing = [CLASSES[Category.OBJECTS][k] for k, v in cands[split].items() if not v]
        if missing:
            raise UsageError(f"no foregrounds of class {', '.join(missing)} for split {split.display}")
    return cands[split]


def _make_image(job: tuple[Split, int, int]) -> tuple[str, int, int, str, dict]:
    """Generate image ``index`` (0-based) of ``split`` in spec group ``group``; writes the JPEG."""
    split, index, group = job
    cfg: SynthConfig = _STATE["cfg"]
    g = SPEC_GROUPS[group]
    rng = np.random.default_rng(stable_seed(cfg.seed, "image", split.value, index))
    w0, h0 = g.sizes[int(rng.integers(len(g.sizes)))]
    W, H = max(int(round(w0 * cfg.res)), 16), max(int(round(h0 * cfg.res)), 16)
    if cfg.size is not None:
        W, H = cfg.size
    pool = SPLIT_POOL[split]
    if _STATE["bgs"] is None:
        bi = int(rng.integers(POOL_SIZE[pool]))
        base = (max(int(960 * cfg.res), 8), max(int(540 * cfg.res), 8))  # one cached drawing per background
        bg, bg_name = procedural(cfg.seed, pool, bi, W, H, base), f"{pool.value}/{bi}"
    else:
        files = _STATE["bgs"][pool]
        f = files[int(rng.integers(len(files)))]
        bg, bg_name = load_background(f, W, H), f"{pool.value}/{f.name}"
    cands = _candidates(split)
    for _attempt in range(MAX_ATTEMPTS):  # re-draw the rare layout in which every object is dropped
        lo, hi = cfg.objects(group)
        n_obj = int(rng.integers(lo, hi + 1))
        placements = []
        for _ in range(n_obj):
            cls = int(rng.integers(len(cands)))  # each object class equally likely
            keys = cands[cls]
            fg = _STATE["src"].get(keys[int(rng.integers(len(keys)))])
            s = float(rng.uniform(*g.scale))
            fw, fh = scaled_size(fg, s)
            if fw > W or fh > H:  # too large for this canvas: shrink to fit
                s *= min(W / fw, H / fh) * 0.98
                fw, fh = scaled_size(fg, s)
            tx = int(rng.integers(0, W - fw + 1))
            ty = int(rng.integers(0, H - fh + 1))
            placements.append(Placement(fg, s, tx, ty))
        img, inst = composite(bg, placements, cfg.min_visible)
        if inst[Category.OBJECTS]:
            break
    name = f"{index + 1:06d}.jpg"
    ok, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality]
    )
    (_STATE["out"] / split.value / "images" / name).write_bytes(buf.tobytes())
    # the worker writes this image's YOLO labels too; the parent assembles the COCO files
    by_cat = {c.value: v for c, v in inst.items()}
    write_yolo_labels(_STATE["out"], split, _record(index + 1, name, W, H, bg_name, by_cat))
    return name, W, H, bg_name, by_cat


def _jobs(cfg: SynthConfig, split: Split) -> list[tuple[Split, int, int]]:
    jobs, i = [], 0
    for group, n in enumerate(cfg.plan(split)):
        for _ in range(n):
            jobs.append((split, i, group))
            i += 1
    return jobs


def _run(cfg: SynthConfig, out_dir: Path, jobs: list) -> Iterator[tuple[str, int, int, str, dict]]:
    if cfg.workers == 1:
        _init_worker(cfg, str(out_dir))
        for j in jobs:
            yield _make_image(j)
        return
    ctx = mp.get_context("spawn")
    with ctx.Pool(cfg.workers, initializer=_init_pool_worker, initargs=(cfg, str(out_dir))) as pool:
        yield from pool.imap(_make_image, jobs, chunksize=4)


def _record(image_id: int, name: str, w: int, h: int, background: str, inst: dict) -> ImageRecord:
    per = {}
    for c in CATEGORIES:
        per[c] = tuple(
            Instance(
                class_id=k, polygons=tuple(np.asarray(p) for p in polys), id=j + 1, source=src, visible=vis
            )
            for j, (k, polys, src, vis) in enumerate(inst[c.value])
        )
    return ImageRecord(id=image_id, file_name=name, width=w, height=h, instances=per, background=background)


def synthesize(
    out: str | Path,
    cfg: SynthConfig,
    overwrite: bool = False,
    progress: Callable[[int], object] | None = None,
) -> dict[Split, SplitStatistics]:
    """Generate the dataset at ``out``; returns each split's statistics (as the manifest has them).
    Built in a temporary sibling folder and renamed into place at the end, so a failed run leaves
    nothing half-written."""
    out = Path(out)
    if out.exists() and out.is_dir() and any(out.iterdir()) and not overwrite:
        raise UsageError(f"{out}: folder exists and is not empty (use --overwrite)")
    if cfg.foregrounds:
        FolderSource(Path(cfg.foregrounds))  # validate the manifest before any work
    if cfg.backgrounds:
        folder_pools(Path(cfg.backgrounds))
    with atomic_dir(out, overwrite) as tmp:
        stats: dict[Split, SplitStatistics] = {}
        jobs = [j for split in cfg.splits for j in _jobs(cfg, split)]
        for split in cfg.splits:
            (tmp / split.value / "images").mkdir(parents=True, exist_ok=True)
        recs: dict[Split, list[ImageRecord]] = {s: [] for s in cfg.splits}
        # one worker pool for every split: each worker renders a foreground once and keeps it
        for (split, _i, _g), (name, w, h, bg, inst) in zip(jobs, _run(cfg, tmp, jobs), strict=True):
            recs[split].append(_record(len(recs[split]) + 1, name, w, h, bg, inst))
            if progress:
                progress(1)
        for split in cfg.splits:
            write_split_annotations(tmp, split, recs[split], yolo=False)
            stats[split] = split_statistics(recs[split])
        manifest = {
            "format": "momaviz-moma",
            "format_version": FORMAT_VERSION,
            "taxonomy": taxonomy.as_dict(),
            "splits": {s.value: msgspec.to_builtins(st) for s, st in stats.items()},
            "generator": {
                "tool": "momaviz synth",
                "momaviz_version": __version__,
                "preset": cfg.preset.value,
                "scale": cfg.scale,
                "seed": cfg.seed,
                "resolution": cfg.res,
                "object_resolution": cfg.object_res,
                "objects_per_image": [list(cfg.objects(i)) for i in range(len(SPEC_GROUPS))],
                "size": list(cfg.size) if cfg.size else None,
                "min_visible": cfg.min_visible,
                "jpeg_quality": cfg.jpeg_quality,
                "foregrounds": cfg.foregrounds or "builtin",
                "backgrounds": cfg.backgrounds or "procedural",
                "spec_groups": [asdict(g) for g in SPEC_GROUPS],
                "images_per_group": {s.value: cfg.plan(s) for s in cfg.splits},
            },
            "part_table": PART_TABLE if not cfg.foregrounds else None,
        }
        write_json_atomic(tmp / MANIFEST, manifest, indent=1)
    log.info("%s: %s", out, ", ".join(f"{s.value} {st.images} images" for s, st in stats.items()))
    return stats


def total_images(cfg: SynthConfig) -> int:
    return sum(sum(cfg.plan(s)) for s in cfg.splits)
