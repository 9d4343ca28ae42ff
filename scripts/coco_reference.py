"""What the benchmark scripts share: a ground-truth annotation made from a polygon, and plain
pycocotools' per-class AP at IoU 0.5 on a results list (the independent reference).

usage (from a shell script): python scripts/coco_reference.py GT.json RESULTS.json
  prints the per-class box and mask AP50 over every detection, as JSON
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
from pathlib import Path

import numpy as np
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval


def polygon_annotation(ann_id: int, image_id: int, cls: int, p: np.ndarray, h: int, w: int) -> dict:
    """A COCO annotation of the (N, 2) polygon ``p``: bbox xywh from its extremes, area from its mask."""
    x0, y0 = p.min(0)
    x1, y1 = p.max(0)
    return {
        "id": ann_id,
        "image_id": image_id,
        "category_id": cls,
        "iscrowd": 0,
        "segmentation": [p.round(2).reshape(-1).tolist()],
        "bbox": [round(float(v), 2) for v in (x0, y0, x1 - x0, y1 - y0)],
        "area": float(mask_utils.area(mask_utils.frPyObjects([p.reshape(-1).tolist()], h, w))[0]),
    }


def per_class_ap(
    gt: COCO, dets: list[dict], iou_type: str, iou_thrs: list[float] | None = (0.5,)
) -> list[float | None]:
    """pycocotools' AP at IoU 0.5 per class (101-point, COCO's definition) of ``dets`` (copied; for
    masks their boxes are dropped so the mask area is used); ``iou_thrs=None``: COCOeval's ten."""
    with contextlib.redirect_stdout(io.StringIO()):
        ds = [
            {k: v for k, v in d.items() if not (iou_type == "segm" and k == "bbox") and k != "file_name"}
            for d in dets
        ]
        e = COCOeval(gt, gt.loadRes(ds), iou_type)
        if iou_thrs is not None:
            e.params.iouThrs = np.array(iou_thrs)
        e.evaluate()
        e.accumulate()
    prec = e.eval["precision"][0, :, :, 0, -1]
    return [
        float(prec[:, k][prec[:, k] > -1].mean()) if (prec[:, k] > -1).any() else None
        for k in range(prec.shape[1])
    ]


def load_gt(path: str) -> COCO:
    with contextlib.redirect_stdout(io.StringIO()):
        return COCO(str(path))


if __name__ == "__main__":
    gt = load_gt(sys.argv[1])
    dets = json.loads(Path(sys.argv[2]).read_text())
    ids = {im["file_name"]: im["id"] for im in gt.dataset["images"]}
    for d in dets:  # Ultralytics 8.4 keys its entries by file_name too
        if "file_name" in d:
            d["image_id"] = ids[d["file_name"]]
    print(json.dumps({t: per_class_ap(gt, dets, t) for t in ("bbox", "segm")}))
