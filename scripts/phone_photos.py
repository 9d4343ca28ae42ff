"""Phone photos annotated in LabelMe, for trying intake by hand: a folder of JPEGs stored as a
phone stores them (the sensor's pixels, turned by an EXIF orientation tag) with LabelMe files as
LabelMe writes them for those photos (sizes and points in the upright frame it shows).

The scenes are a synthesized Test-S image's (the mini preset), so every object is annotated.

    python scripts/phone_photos.py OUT [--seed 0]
    momaviz import labelme ds OUT --split test-i && momaviz check ds && momaviz view ds -o v.rrd

OUT gets ``phone-6.jpg`` (orientation 6: the phone held upright, turned 90 degrees clockwise to
show) and ``phone-8.jpg`` (orientation 8), each with its ``.json``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from momaviz.data import upright
from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CATEGORIES, CLASSES, Split
from momaviz.synth.generate import SynthConfig, synthesize

# the stored (sensor) pixels of an upright view, for each orientation: Pillow's inverse of exif_transpose
_INVERSE = {6: Image.Transpose.ROTATE_90, 8: Image.Transpose.ROTATE_270}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as d:
        synthesize(Path(d) / "ds", SynthConfig(scale=0.2, seed=a.seed, splits=(Split.TEST_S,)))
        data = load_split(Path(d) / "ds", Split.TEST_S)
        recs = sorted(data.images, key=lambda r: -len(r.of(CATEGORIES[0])))[:2]
        for rec, o in zip(recs, (6, 8), strict=True):
            up = Image.fromarray(upright.read_rgb(data.image_path(rec)))
            if up.width > up.height:  # a phone photo held upright: taller than wide
                up = up.transpose(Image.Transpose.ROTATE_90)
                turn = True
            else:
                turn = False
            stored = up.transpose(_INVERSE[o])
            exif = stored.getexif()
            exif[upright.ORIENTATION_TAG] = o
            name = f"phone-{o}.jpg"
            stored.save(a.out / name, "JPEG", quality=92, exif=exif.tobytes())
            shapes = []
            for c in CATEGORIES:
                for k, inst in enumerate(rec.of(c)):
                    for poly in inst.polygons:
                        pts = poly.copy()
                        if turn:  # the scene was turned 90 degrees counter-clockwise to stand upright
                            pts = np.stack([pts[:, 1], rec.width - pts[:, 0]], 1)
                        shapes.append({"label": CLASSES[c][inst.class_id], "points": np.round(pts, 2).tolist(),
                                       "group_id": k if len(inst.polygons) > 1 else None, "description": "",
                                       "shape_type": "polygon", "flags": {}})  # fmt: skip
            doc = {"version": "6.3.1", "flags": {}, "shapes": shapes, "imagePath": name, "imageData": None,
                   "imageHeight": up.height, "imageWidth": up.width}  # fmt: skip
            (a.out / name).with_suffix(".json").write_text(json.dumps(doc, indent=1))
            print(f"{a.out / name}: stored {stored.width}x{stored.height}, EXIF orientation {o}, "
                  f"shown {up.width}x{up.height}, {len(shapes)} shapes")  # fmt: skip


if __name__ == "__main__":
    main()
