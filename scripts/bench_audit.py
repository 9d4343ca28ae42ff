"""Benchmark: how many planted annotation errors ``momaviz audit`` finds (issue 43).

Synthesizes a set (the mini preset at ``--scale``: 10 gives 400 Val-S1 images), plants errors of
each kind at ``--rate`` of each category's instances (``momaviz plant``), makes noisy-oracle
predictions from the *clean* ground truth (a good model: ``--oracle-miss`` of the instances
missed, no class swaps; ``--noisy``: the oracle's defaults; ``--checkpoint``: a trained model's
predictions instead), runs ``audit`` on the planted copy, and prints per kind: the number
planted, recall in the top K (K = twice the planted count, in that kind's ranking) and precision at
K, beside hotcoco's ``image_diagnostics()`` label-error candidates (``missing_annotation``,
``wrong_label``, ranked by their detection's score) on the same files; and the audit's wall time.

A candidate finds a planted error when it names the same annotation and kind; a ``missing``
candidate finds a removed instance when its box overlaps the removed one's at IoU >= 0.5.

``--images N`` audits the first N images only. ``--against TREE`` also times the audit alone, in
fresh processes, with the package of another checkout (``git worktree add TREE REV``) and with this
one, interleaved, ``--pairs`` times on the same files and predictions: the seconds of each, their
median ratio, and whether the two give the same candidates of the kinds both have (the model's
four and the two structural ones: kind, image, annotation, score, box, in rank order).

usage: python scripts/bench_audit.py [--scale 10] [--preset mini] [--rate 0.05] [--seed 0]
       [--work DIR] [--images N] [--against TREE --pairs 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import msgspec
from pycocotools import mask as mask_utils

from momaviz.analysis.audit import AuditSource, audit
from momaviz.data.dataset import load_split
from momaviz.data.plant import plant_errors
from momaviz.data.taxonomy import CATEGORIES, CLASSES, Category, Split
from momaviz.predictions.detections import Result
from momaviz.predictions.oracle import oracle_results
from momaviz.predictions.store import GroundTruthHeads, Predictions
from momaviz.synth.generate import Preset, SynthConfig, synthesize

S = Split.VAL_S1
KINDS = ("missing", "wrong_class", "bad_location", "spurious")


def _found(kind: str, cand: list, planted: list) -> int:
    """How many of ``planted`` (one kind) the candidates find."""
    if kind != "missing":
        keys = {(c.category, c.image_id, c.annotation_id) for c in cand}
        return sum((p.category, p.image_id, p.annotation_id) in keys for p in planted)
    n = 0
    for p in planted:
        boxes = [c.bbox for c in cand if c.category == p.category and c.image_id == p.image_id]
        if boxes and max(mask_utils.iou([p.bbox], boxes, [0] * len(boxes)).ravel()) >= 0.5:
            n += 1
    return n


@dataclass(frozen=True)
class _Their:
    """One of hotcoco's candidates, as the recall counting reads a candidate."""

    category: str
    image_id: int
    annotation_id: int | None
    bbox: list[float] | None


def _hotcoco(root: Path, preds: Predictions) -> dict[str, list]:
    """hotcoco's label-error candidates as (category, image, annotation id or box) per kind."""
    import hotcoco

    out: dict[str, list] = {"missing": [], "wrong_class": []}
    data = load_split(root, S)
    for c in CATEGORIES:
        gt = data.coco(c)
        coco = hotcoco.COCO(gt)
        dets = msgspec.to_builtins(preds.get(S, c) or [])
        ev = hotcoco.COCOeval(coco, coco.loadRes(dets) if dets else coco.loadRes([]), "segm")
        ev.evaluate()
        errs = ev.image_diagnostics(iou_thr=0.5, score_thr=0.5)["label_errors"]
        for e in sorted(errs, key=lambda e: -e["dt_score"]):
            kind = {"missing_annotation": "missing", "wrong_label": "wrong_class"}.get(e["type"])
            if kind is None:
                continue
            box = dets[e["dt_id"] - 1]["bbox"] if kind == "missing" else None  # ids 1.. in list order
            out[kind].append(_Their(c.value, e["image_id"], e["gt_id"], box))
    return out


def _twins(res, doc, ids: set[int], data_clean) -> None:
    """The model-free twin candidates: how many, how many on images with a planted error of their
    category, and how many the same checks raise on the clean set (model-free: no predictions)."""
    twin = [c for c in res.candidates if c.kind in ("missing_twin", "twins_disagree")]
    hit = {(e.category, e.image_id) for e in doc.errors if e.image_id in ids}
    regions = (Category.GRASP_TYPES, Category.TASK_REGIONS)
    clean = audit(
        [data_clean], Predictions({(S, c): [] for c in regions}), regions, AuditSource("clean", None, "none")
    )
    n_clean = sum(c.kind in ("missing_twin", "twins_disagree") for c in clean.candidates)
    print(f"model-free twin candidates: {sum(c.kind == 'missing_twin' for c in twin)} missing_twin, "
          f"{sum(c.kind == 'twins_disagree' for c in twin)} twins_disagree; "
          f"{sum((c.category, c.image_id) in hit for c in twin)} of them on images with a planted error of their "
          f"category; on the clean set: {n_clean}")  # fmt: skip


def _oracle(data_clean, seed: int, noisy: bool, miss: float) -> tuple[Predictions, dict]:
    """Noisy-oracle predictions from the clean ground truth (a good model, or the oracle's defaults)."""
    good = {} if noisy else dict(miss=miss, swap=0.0, score_range=(0.5, 1.0), false_pos_scores=(0.0, 0.5))
    preds = Predictions({(S, c): [msgspec.convert(e, Result) for e in oracle_results(data_clean, c, seed=seed + 2, **good)]
                         for c in CATEGORIES})  # fmt: skip
    return preds, good


def _first(data, n: int | None):
    return data if not n else dataclasses.replace(data, images=data.images[:n])


def _time_only(a: argparse.Namespace) -> None:
    """One timed audit of the planted copy already in ``--work``: prints seconds and the file's sha256."""
    heads = GroundTruthHeads(a.work / "planted")
    heads.validate(S)
    data = _first(heads.split_data(S), a.images)
    preds, _ = _oracle(_first(load_split(a.work / "clean", S), a.images), a.seed, a.noisy, a.oracle_miss)
    t0 = time.perf_counter()
    res = audit([data], preds, CATEGORIES, AuditSource(str(a.work / "planted"), None, "noisy oracle"))
    secs = time.perf_counter() - t0
    common = [(c.kind, c.category, c.image_id, c.annotation_id, c.score, c.bbox) for c in res.candidates
              if c.kind in KINDS or c.kind in ("region_outside_objects", "object_without_grasp_types")]  # fmt: skip
    print(f"{secs:.3f} {hashlib.sha256(repr(common).encode()).hexdigest()}")


def _against(a: argparse.Namespace, here: Path) -> None:
    """The audit alone, timed in fresh processes with ``--against``'s package and this one's."""
    args = [sys.executable, __file__, "--time-only", "--work", str(a.work), "--seed", str(a.seed),
            "--oracle-miss", str(a.oracle_miss)] + (["--images", str(a.images)] if a.images else []) + (
            ["--noisy"] if a.noisy else [])  # fmt: skip
    secs: dict[str, list[float]] = {"before": [], "now": []}
    shas: dict[str, set[str]] = {"before": set(), "now": set()}
    for _ in range(a.pairs):
        for name, tree in (("before", a.against), ("now", here)):
            env = dict(os.environ, PYTHONPATH=str(tree))
            out = subprocess.run(args, env=env, capture_output=True, text=True, check=True).stdout.split()
            secs[name].append(float(out[-2]))
            shas[name].add(out[-1])
    ratios = [b / n for b, n in zip(secs["before"], secs["now"], strict=True)]
    print(f"audit alone, {a.pairs} pairs: before ({a.against}) {statistics.median(secs['before']):.1f} s, "
          f"now {statistics.median(secs['now']):.1f} s (medians), before/now x{statistics.median(ratios):.2f} "
          f"({', '.join(f'{r:.2f}' for r in ratios)}); same candidates: {shas['before'] == shas['now'] and len(shas['now']) == 1}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=10)
    ap.add_argument(
        "--preset", default="mini", help="synth's preset (full: the thesis's sizes, Val-S1 2,000 images)"
    )
    ap.add_argument("--rate", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--oracle-miss", type=float, default=0.03)
    ap.add_argument(
        "--noisy", action="store_true", help="the oracle's defaults instead (confident false positives)"
    )
    ap.add_argument("--checkpoint", type=Path, help="a trained model's predictions instead of the oracle's")
    ap.add_argument("--work", type=Path, default=None)
    ap.add_argument("--images", type=int, default=None, help="audit the first N images only")
    ap.add_argument(
        "--against", type=Path, help="another checkout: time the audit alone with its package too"
    )
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--time-only", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.time_only:
        return _time_only(a)
    work = a.work or Path(tempfile.mkdtemp(prefix="bench-audit-"))
    clean, planted_root = work / "clean", work / "planted"
    if not clean.is_dir():
        synthesize(
            clean,
            SynthConfig(Preset(a.preset), scale=a.scale, seed=a.seed, splits=(S,), workers=2),
            overwrite=True,
        )
    doc = plant_errors(clean, planted_root, a.rate, a.seed + 1, (S,), overwrite=True)
    data_clean = load_split(clean, S)
    heads = GroundTruthHeads(planted_root)
    heads.validate(S)
    data = _first(heads.split_data(S), a.images)
    data_clean = _first(data_clean, a.images)
    if a.checkpoint is not None:  # the model predicts on the planted images (the clean ones' pixels)
        from momaviz.pipelines.predict import ModelSource, predict

        preds, _ = predict([data], ModelSource((a.checkpoint,)).load(), 0.05)
        print(f"model: {a.checkpoint}")
    else:
        preds, good = _oracle(data_clean, a.seed, a.noisy, a.oracle_miss)
        print(f"oracle: {good or 'the defaults'} (boxes and masks jittered by 8% of their size)")
    t0 = time.perf_counter()
    res = audit(
        [data], preds, CATEGORIES, AuditSource(str(planted_root), None, str(a.checkpoint or "noisy oracle"))
    )
    secs = time.perf_counter() - t0
    theirs = _hotcoco(planted_root, preds)
    n_inst = sum(len(r.of(c)) for r in data_clean.images for c in CATEGORIES)
    print(f"{len(data.images)} Val-S1 images, {n_inst} instances, rate {a.rate}, audit {secs:.1f} s, "
          f"{len(res.candidates)} candidates")  # fmt: skip
    print(
        f"{'kind':<14}{'planted':>8}{'K':>6}{'recall@K':>10}{'prec@K':>8}{'hotcoco recall@K':>18}{'prec@K':>8}"
    )
    ids = {r.id for r in data.images}
    for kind in KINDS:
        planted = [e for e in doc.errors if e.kind == kind and e.image_id in ids]
        k = 2 * len(planted)
        mine = [c for c in res.candidates if c.kind == kind][:k]
        found = _found(kind, mine, planted)
        line = f"{kind:<14}{len(planted):>8}{k:>6}{found / max(len(planted), 1):>10.3f}{found / max(len(mine), 1):>8.3f}"
        if kind in theirs:
            th = theirs[kind][:k]
            f2 = _found(kind, th, planted)
            line += f"{f2 / max(len(planted), 1):>18.3f}{f2 / max(len(th), 1):>8.3f}"
        else:
            line += f"{'(no such kind)':>18}{'':>8}"
        print(line)
    _twins(res, doc, ids, data_clean)
    print(f"classes: {', '.join(f'{c.value} {len(CLASSES[c])}' for c in CATEGORIES)}; work folder {work}")
    if a.against is not None:
        a.work = work
        _against(a, Path(__file__).resolve().parents[1])


if __name__ == "__main__":
    main()
