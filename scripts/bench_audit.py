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

usage: python scripts/bench_audit.py [--scale 10] [--rate 0.05] [--seed 0] [--work DIR]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import msgspec
from pycocotools import mask as mask_utils

from momaviz.analysis.audit import AuditSource, audit
from momaviz.data.dataset import load_split
from momaviz.data.plant import plant_errors
from momaviz.data.taxonomy import CATEGORIES, CLASSES, Split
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
    a = ap.parse_args()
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
    data = heads.split_data(S)
    if a.checkpoint is not None:  # the model predicts on the planted images (the clean ones' pixels)
        from momaviz.pipelines.predict import ModelSource, predict

        preds, _ = predict([data], ModelSource((a.checkpoint,)).load(), 0.05)
        print(f"model: {a.checkpoint}")
    else:
        good = (
            {}
            if a.noisy
            else dict(miss=a.oracle_miss, swap=0.0, score_range=(0.5, 1.0), false_pos_scores=(0.0, 0.5))
        )
        preds = Predictions({(S, c): [msgspec.convert(e, Result) for e in oracle_results(data_clean, c, seed=a.seed + 2, **good)]
                             for c in CATEGORIES})  # fmt: skip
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
    for kind in KINDS:
        planted = [e for e in doc.errors if e.kind == kind]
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
    print(f"classes: {', '.join(f'{c.value} {len(CLASSES[c])}' for c in CATEGORIES)}; work folder {work}")


if __name__ == "__main__":
    main()
