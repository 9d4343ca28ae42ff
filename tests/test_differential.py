"""Differential tests: momaviz reads each format as that format's reference reader reads it.

hypothesis writes valid but unusual files (EXIF orientations 1-8 and none, id gaps, zero and
negative ids, name spellings, RLE and polygons, crowd regions, renumbered ids, images sharing a
name, YOLO ``names`` as lists and dicts, label rows that repeat, LabelMe images embedded or beside,
rectangles and groups). For each file, what momaviz decodes (image size, class name, mask or
polygon, pixels) equals what the reference reader decodes, or momaviz refuses it in one line,
where the reference reader refuses it too or the file reads two ways (the generator says which).

References: Pillow's ``ImageOps.exif_transpose`` (images), pycocotools' ``COCO`` and ``loadRes`` (COCO ground
truth and results), Ultralytics' ``check_class_names`` and ``verify_image_label`` (YOLO), labelme's
``LabelFile`` (LabelMe); the last two from ``.venv/reference`` (``tests/reference_readers.py``).
``import coco`` of files with ids under 1 is checked against pycocotools' reading of the source
under the renumbering dataset.json records (a quarter of the count). The number of files each
test generated is printed at the end of the run.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from PIL import Image, ImageOps
from pycocotools import mask as mask_utils

from momaviz.data import taxonomy, upright
from momaviz.data.dataset import load_split
from momaviz.data.geometry import polygon_area, polygons_bbox_xywh, polygons_to_rle
from momaviz.data.taxonomy import CATEGORIES, CLASSES, Category, Split
from momaviz.errors import DatasetError, PredictionsError
from momaviz.importers.coco import SplitSource, import_coco
from momaviz.importers.common import ImportOptions, OtherClasses
from momaviz.importers.labelme import import_labelme
from momaviz.importers.yolo import import_yolo
from momaviz.predictions.detections import read_results, rle_for_pycocotools
from momaviz.predictions.store import GroundTruthHeads
from momaviz.scoring.matching import result_box_xywh

from . import reference_readers as ref

EXAMPLES = int(os.environ.get("MOMAVIZ_DIFFERENTIAL_EXAMPLES", "2000"))
SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,  # the same files on every run: CI is reproducible
    database=None,
    suppress_health_check=list(HealthCheck),
)
S = Split.VAL_S1
OBJ = Category.OBJECTS
DROP = ImportOptions(other_classes=OtherClasses.DROP)
pytestmark = pytest.mark.timeout(900)


def one_line(e: Exception) -> str:
    msg = str(e)
    assert msg and "\n" not in msg, msg
    return msg


def spell(name: str, how: int) -> str:
    """A class name as other tools spell it: as is, upper case, title case with spaces, hyphens."""
    return [name, name.upper(), name.replace("_", " ").title(), name.replace("_", "-")][how]


# ------------------------------------------------------------------------------------------- images

FORMATS = {"JPEG": ".jpg", "PNG": ".png", "WEBP": ".webp"}


def write_image(path: Path, w: int, h: int, orientation: int, fmt: str, seed: int) -> np.ndarray:
    """A (h, w) stored image of random blocks with EXIF ``orientation`` (0: no tag, 9: a value
    outside 1-8); returns the stored RGB pixels."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (max(1, h // 4), max(1, w // 4), 3), dtype=np.uint8)
    px = np.asarray(Image.fromarray(small).resize((w, h), Image.NEAREST))
    im = Image.fromarray(px)
    kw: dict = {"quality": 95} if fmt == "JPEG" else {"lossless": True} if fmt == "WEBP" else {}
    if orientation:
        exif = im.getexif()
        exif[upright.ORIENTATION_TAG] = orientation
        kw["exif"] = exif.tobytes()
    im.save(path, fmt, **kw)
    return px


@SETTINGS
@given(
    w=st.integers(1, 24),
    h=st.integers(1, 24),
    orientation=st.integers(0, 9),
    fmt=st.sampled_from(sorted(FORMATS)),
    seed=st.integers(0, 2**16),
)
def test_images_are_read_upright_as_pillow_shows_them(w, h, orientation, fmt, seed):
    utils = ref.ultralytics()
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"x{FORMATS[fmt]}"
        write_image(p, w, h, orientation, fmt, seed)
        with Image.open(p) as im:
            want = np.asarray(ImageOps.exif_transpose(im).convert("RGB")).astype(int)
        with Image.open(p) as im:
            assert upright.size(p) == utils.exif_size(im)  # Ultralytics' frame for labels
        got = upright.read_rgb(p).astype(int)
        assert upright.size(p) == (want.shape[1], want.shape[0])
        assert got.shape == want.shape
        if fmt == "JPEG":  # two JPEG decoders: equal up to rounding of the colour upsampling
            assert np.abs(got - want).mean() < 2.0
        else:
            assert (got == want).all()
        shown = upright.display_bytes(p.read_bytes(), p)  # what a recording is given
        with Image.open(io.BytesIO(shown)) as im:
            assert ImageOps.exif_transpose(im).size == (want.shape[1], want.shape[0]) == im.size
    ref.count("images (Pillow)", "read alike")


# ------------------------------------------------------------------------------------- COCO files


@st.composite
def coco_files(draw):
    """An objects file with its quirks, and which of them make it ambiguous (``refuse``)."""
    n_img = draw(st.integers(1, 3))
    img_ids = draw(st.lists(st.integers(1, 10**6), min_size=n_img, max_size=n_img, unique=True))
    images = [
        {
            "id": i,
            "file_name": f"im{k}.jpg",
            "width": draw(st.integers(8, 32)),
            "height": draw(st.integers(8, 32)),
        }
        for k, i in enumerate(img_ids)
    ]
    refuse = []
    if n_img > 1 and draw(st.integers(0, 9)) == 0:
        images[1]["file_name"] = images[0]["file_name"]
        refuse.append("two images, one file name")
    classes = draw(st.permutations(range(4)))[: draw(st.integers(1, 4))]
    naming = draw(st.sampled_from(["named", "named", "named", "unnamed", "partial", "twice"]))
    if naming == "unnamed":
        cats = [{"id": c + 1} for c in classes]  # the taxonomy's ids
    else:
        ids = draw(st.lists(st.integers(-3, 60), min_size=len(classes), max_size=len(classes), unique=True))
        cats = [{"id": i, "name": spell(CLASSES[OBJ][c], draw(st.integers(0, 3)))}
                for i, c in zip(ids, classes, strict=True)]  # fmt: skip
        if naming == "partial" and len(cats) > 1:
            del cats[draw(st.integers(0, len(cats) - 1))]["name"]
            refuse.append("a category without a name among named ones")
        if naming == "twice":
            other = CLASSES[OBJ][draw(st.sampled_from([c for c in range(4) if c != classes[0]]))]
            cats.append({"id": cats[0]["id"], "name": other})
            refuse.append("an id listed twice with two names")
    draw(st.randoms()).shuffle(cats)
    anns = []
    for k in range(draw(st.integers(0, 5))):
        im = draw(st.sampled_from(images))
        w, h = im["width"], im["height"]
        cat = draw(st.sampled_from(cats))
        kind = draw(st.sampled_from(["polygon", "polygon", "rle", "rle_list"]))
        if kind == "polygon":
            parts = [
                [float(draw(st.integers(-2 * 4, (w + 2) * 4))) / 4 if j % 2 == 0 else float(draw(st.integers(-8, (h + 2) * 4))) / 4
                 for j in range(2 * draw(st.integers(3, 6)))]
                for _ in range(draw(st.integers(1, 2)))
            ]  # fmt: skip
            # a polygon of no area is malformed (never matched): check refuses it, so none is made
            assume(all(polygon_area(np.reshape(q, (-1, 2))) > 0 for q in parts))
            rle = mask_utils.merge(mask_utils.frPyObjects(parts, h, w))
            seg: object = parts
        else:
            m = np.zeros((h, w), np.uint8, order="F")
            x0, y0 = draw(st.integers(0, w - 1)), draw(st.integers(0, h - 1))
            m[y0 : y0 + draw(st.integers(1, h)), x0 : x0 + draw(st.integers(1, w))] = 1
            rle = mask_utils.encode(m)
            if kind == "rle":
                seg = {"size": [h, w], "counts": rle["counts"].decode()}
            else:
                flat = m.flatten(order="F")
                runs, cur, n = [], 0, 0
                for v in flat:
                    if v != cur:
                        runs.append(n)
                        cur, n = v, 0
                    n += 1
                runs.append(n)
                seg = {"size": [h, w], "counts": runs}
        if kind == "polygon":  # the extent and area of the polygons, as annotation tools write them
            box = list(polygons_bbox_xywh([np.reshape(q, (-1, 2)) for q in parts]))
            area = sum(polygon_area(np.reshape(q, (-1, 2))) for q in parts)
        else:
            box, area = mask_utils.toBbox(rle).tolist(), float(mask_utils.area(rle))
        anns.append({"id": k + 1, "image_id": im["id"], "category_id": cat["id"], "segmentation": seg,
                     "area": float(area), "bbox": [float(v) for v in box],
                     "iscrowd": int(kind != "polygon" and draw(st.booleans()))})  # fmt: skip
    return {"images": images, "annotations": anns, "categories": cats}, refuse


def _pycocotools(path: Path):
    from pycocotools.coco import COCO

    with contextlib.redirect_stdout(io.StringIO()):
        return COCO(str(path))


@SETTINGS
@given(case=coco_files())
def test_coco_ground_truth_is_read_as_pycocotools_reads_it(case):
    data, refuse = case
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        ann_dir = root / S.value / "annotations"
        ann_dir.mkdir(parents=True)
        (ann_dir / "objects.json").write_text(json.dumps(data))
        for c in CATEGORIES[1:]:
            empty = {"images": data["images"], "annotations": [], "categories": taxonomy.coco_categories(c)}
            (ann_dir / f"{c.value}.json").write_text(json.dumps(empty))
        try:
            split = GroundTruthHeads(root).split_data(S)  # what eval, analyze and the recordings read
        except DatasetError as e:
            one_line(e)
            assert refuse, f"refused a file pycocotools reads alike: {e}"
            ref.count("COCO (pycocotools)", "refused: reads two ways")
            return
        assert not refuse, f"read a file that reads two ways ({refuse})"
        coco = _pycocotools(ann_dir / "objects.json")
        recs = split.by_id()
        for a in coco.dataset["annotations"]:
            im = coco.imgs[a["image_id"]]
            rec = recs[a["image_id"]]
            assert (rec.width, rec.height, rec.file_name) == (im["width"], im["height"], im["file_name"])
            inst = next(i for i in rec.of(OBJ) if i.id == a["id"])
            name = coco.cats[a["category_id"]].get("name")
            want = taxonomy.find_class(name, OBJ)[1] if name is not None else a["category_id"] - 1
            assert inst.class_id == want
            assert inst.iscrowd == bool(a["iscrowd"])
            ours = (
                rle_for_pycocotools(inst.rle)
                if inst.rle is not None
                else polygons_to_rle(inst.polygons, rec.height, rec.width)
            )
            assert (mask_utils.decode(ours) == coco.annToMask(a)).all()
        assert sum(len(r.of(OBJ)) for r in split.images) == len(coco.dataset["annotations"])
    ref.count("COCO (pycocotools)", "read alike")


# ------------------------------------------------------------------------------------------- YOLO


def assert_same_polygons(got: list, want: list, atol: float) -> None:
    """The same (class, (N, 2) polygon) pairs on both sides, in any order, points within ``atol``
    (momaviz keeps 0.01 px; Ultralytics reads float32)."""
    left = list(got)
    for c, p in want:
        k = next(
            (
                j
                for j, (c2, q) in enumerate(left)
                if c2 == c and q.shape == p.shape and np.allclose(q, p, atol=atol)
            ),
            None,
        )
        assert k is not None, (
            f"{c} {p.tolist()} not read by momaviz (it read {[(c2, q.tolist()) for c2, q in left]})"
        )
        left.pop(k)
    assert not left, f"momaviz read more: {left}"


YOLO_NAMES = [*CLASSES[OBJ], "giraffe", "spoon"]


@st.composite
def yolo_sets(draw):
    """A data.yaml's names (their YAML form), images and label lines, and whether the names read
    two ways (momaviz refuses where Ultralytics keeps one of them)."""
    names = [
        spell(n, draw(st.integers(0, 3)))
        for n in draw(st.permutations(YOLO_NAMES))[: draw(st.integers(1, 6))]
    ]
    form = draw(st.sampled_from(["list", "int keys", "quoted keys", "gap", "two spellings of a key"]))
    two_ways = False
    if form == "list":
        doc: object = names
    elif form == "int keys":
        doc = {i: n for i, n in enumerate(names)}
    elif form == "quoted keys":
        doc = {str(i): n for i, n in enumerate(names)}
    elif form == "gap":
        doc = {i + (i >= 1) * draw(st.integers(1, 3)): n for i, n in enumerate(names)}
    else:
        doc = {**{i: n for i, n in enumerate(names)}, "0": "spoon"}
        two_ways = True
    images = []
    for _ in range(draw(st.integers(1, 2))):
        o = draw(st.integers(0, 8))
        tiny = draw(st.integers(0, 19)) == 0  # under 10 px: Ultralytics skips it
        w, h = (
            (draw(st.integers(8, 9)), draw(st.integers(8, 40)))
            if tiny
            else (draw(st.integers(10, 40)), draw(st.integers(10, 40)))
        )
        lines = []
        for _ in range(draw(st.integers(0, 4))):
            past = draw(st.integers(0, 24)) == 0  # a class past the last, or points past the border
            cls = len(names) if past and draw(st.booleans()) else draw(st.integers(0, len(names) - 1))
            token = f"{cls}.0" if draw(st.integers(0, 4)) == 0 else str(cls)
            lo, hi = (-3, 103) if past else (0, 100)
            pts = [draw(st.integers(lo, hi)) / 100 for _ in range(2 * draw(st.integers(3, 6)))]
            # a polygon of no area is malformed (never matched): check refuses it, so none is made
            shown = (h, w) if o >= 5 else (w, h)  # the upright size, where the labels lie
            assume(polygon_area(np.round(np.reshape(pts, (-1, 2)) * shown, 2)) > 0)
            lines.append(" ".join([token, *(f"{v:g}" for v in pts)]))
            if draw(st.integers(0, 5)) == 0:
                lines.append(lines[-1])  # a repeated row (Ultralytics drops it)
        text = "\n".join(lines) + ("\n" if lines and draw(st.booleans()) else "")
        if draw(st.integers(0, 5)) == 0:
            text = "\ufeff" + text
        images.append((w, h, o, text, draw(st.integers(0, 2**16))))
    return doc, images, two_ways


@SETTINGS
@given(case=yolo_sets())
def test_yolo_datasets_are_read_as_ultralytics_reads_them(case):
    utils = ref.ultralytics()
    names_doc, images, two_ways = case
    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "y"
        (root / "images" / "val").mkdir(parents=True)
        (root / "labels" / "val").mkdir(parents=True)
        (root / "data.yaml").write_text(
            yaml.safe_dump({"path": str(root), "val": "images/val", "names": names_doc})
        )
        files = []
        for k, (w, h, o, text, seed) in enumerate(images):
            p = root / "images" / "val" / f"{k:04d}.jpg"
            write_image(p, w, h, o, "JPEG", seed)
            (root / "labels" / "val" / f"{k:04d}.txt").write_text(text, encoding="utf-8")
            files.append(p)
        # Ultralytics' reading: the names, then each image and label as its dataset loader verifies them
        try:
            names = utils.check_class_names_(yaml.safe_load((root / "data.yaml").read_text())["names"])
            theirs = [utils.verify_image_label((str(p), utils.img2label_paths([str(p)])[0], "", False,
                                                len(names), 0, 0, False)) for p in files]  # fmt: skip
            corrupt = any(t[8] for t in theirs)
        except KeyError:
            names, corrupt = None, True
        try:
            import_yolo(Path(d) / "ds", root / "data.yaml", OBJ, {"val": S}, DROP)
        except DatasetError as e:
            one_line(e)
            assert corrupt or two_ways, f"refused what Ultralytics reads: {e}"
            ref.count("YOLO (Ultralytics)", "refused by both" if corrupt else "refused: reads two ways")
            return
        assert not corrupt and not two_ways, (
            "read what Ultralytics refuses, or a names dict that reads two ways"
        )
        assert names is not None
        split = load_split(Path(d) / "ds", S)
        for rec, t in zip(split.images, theirs, strict=True):
            _, lb, shape, segments = t[:4]
            assert (rec.height, rec.width) == tuple(shape)
            want = [
                (taxonomy.find_class(names[cls], OBJ), seg.astype(np.float64) * (rec.width, rec.height))
                for cls, seg in zip(lb[:, 0].astype(int).tolist(), segments, strict=True)
            ]
            got = [((OBJ, i.class_id), i.polygons[0]) for i in rec.of(OBJ)]
            assert_same_polygons(
                got,
                [(c, p) for c, p in want if c is not None],
                atol=0.011 + 1e-6 * max(rec.width, rec.height),
            )
    ref.count("YOLO (Ultralytics)", "read alike")


# ------------------------------------------------------------------------------------------ LabelMe

LABELS = [n for c in CATEGORIES for n in CLASSES[c]] + ["giraffe"]


@st.composite
def labelme_files(draw):
    w, h, o = draw(st.integers(8, 40)), draw(st.integers(8, 40)), draw(st.integers(0, 8))
    fmt = draw(st.sampled_from(["JPEG", "PNG"]))
    swaps = o >= 5
    up = (h, w) if swaps else (w, h)
    sizes = draw(st.sampled_from(["none", "upright", "upright", "stored"]))
    shapes = []
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(["polygon", "polygon", "rectangle", "point", "line", "circle"]))
        n = {"polygon": draw(st.integers(3, 6)), "rectangle": 2, "point": 1, "line": 2, "circle": 2}[kind]
        pts = [[draw(st.integers(0, up[0] * 2)) / 2, draw(st.integers(0, up[1] * 2)) / 2] for _ in range(n)]
        if kind in ("polygon", "rectangle"):  # one of no area is malformed: check refuses it, none is made
            assume(polygon_area(np.reshape(_polygon({"points": pts, "shape_type": kind}), (-1, 2))) > 0)
        shapes.append({"label": spell(draw(st.sampled_from(LABELS)), draw(st.integers(0, 3))), "points": pts,
                       "group_id": draw(st.sampled_from([None, None, 1, 2])), "shape_type": kind, "flags": {},
                       "description": ""})  # fmt: skip
    return w, h, o, fmt, sizes, draw(st.booleans()), shapes, draw(st.integers(0, 2**16))


def _polygon(shape: dict) -> tuple[float, ...]:
    pts = np.asarray(shape["points"], np.float64)
    if shape["shape_type"] == "rectangle":
        (x1, x2), (y1, y2) = sorted(pts[:, 0]), sorted(pts[:, 1])
        pts = np.array([[x1, y1], [x2, y1], [x2, y2], [x1, y2]])
    return tuple(np.round(pts.reshape(-1), 3))


@SETTINGS
@given(case=labelme_files())
def test_labelme_files_are_read_as_labelfile_reads_them(case):
    label_file = ref.labelme_label_file()
    w, h, o, fmt, sizes, embedded, shapes, seed = case
    with tempfile.TemporaryDirectory() as d:
        src = Path(d) / "src"
        src.mkdir()
        img = src / f"photo{'.jpg' if fmt == 'JPEG' else '.png'}"
        write_image(img, w, h, o, fmt, seed)
        doc: dict = {
            "version": "6.3.1",
            "flags": {},
            "shapes": shapes,
            "imagePath": img.name,
            "imageData": None,
        }
        if embedded:
            doc["imageData"] = base64.b64encode(img.read_bytes()).decode()
            img.rename(src / "elsewhere.bin")  # labelme reads the embedded image, not a file
        frame = (w, h) if embedded or o < 5 else (h, w)  # what labelme shows: an embedded image as stored
        if sizes != "none":
            doc["imageWidth"], doc["imageHeight"] = frame if sizes == "upright" else (w, h)
        (src / "photo.json").write_text(json.dumps(doc))
        try:
            lf = label_file(str(src / "photo.json"))
            theirs = lf.shapes
            with Image.open(io.BytesIO(lf.image_data)) as im:
                their_size = im.size
                their_px = np.asarray(im.convert("RGB")).astype(int)
            refused = None
        except Exception as e:  # labelme's LabelFileReadError
            refused = e
        try:
            import_labelme(Path(d) / "ds", src, S, None, DROP)
        except DatasetError as e:
            one_line(e)
            assert refused is not None, f"refused what labelme reads: {e}"
            ref.count("LabelMe (LabelFile)", "refused by both")
            return
        assert refused is None, f"read what labelme refuses: {refused}"
        split = load_split(Path(d) / "ds", S)
        rec = split.images[0]
        assert (rec.width, rec.height) == their_size
        with Image.open(split.image_path(rec)) as im:
            assert upright.orientation(split.image_path(rec)) is upright.Orientation.NORMAL
            ours_px = np.asarray(im.convert("RGB")).astype(int)
        if not embedded:  # the pixels labelme shows before it encodes them again (JPEG, lossy)
            with Image.open(img) as im:
                their_px = np.asarray(ref.labelme_orient(im).convert("RGB")).astype(int)
        assert ours_px.shape == their_px.shape
        if fmt == "PNG" or o in (0, 1, 9):  # the file as it was, or PNG turned losslessly
            assert (ours_px == their_px).all()
        else:  # a JPEG with its tag dropped, encoded again at quality 95, 4:4:4
            assert np.abs(ours_px - their_px).mean() < 3.0
        want = Counter()
        groups: dict = {}
        for k, s in enumerate(theirs):
            found = taxonomy.find_class(s["label"])
            if s["shape_type"] not in ("polygon", "rectangle") or found is None:
                continue
            key = (s["label"], s["group_id"]) if s["group_id"] is not None else (s["label"], None, k)
            groups.setdefault(key, (found, []))[1].append(_polygon(s))
        for found, polys in groups.values():
            want[(found, tuple(sorted(polys)))] += 1
        got = Counter(
            ((c, i.class_id), tuple(sorted(tuple(np.round(p.reshape(-1), 3)) for p in i.polygons)))
            for c in CATEGORIES
            for i in rec.of(c)
        )
        assert got == want
    ref.count("LabelMe (LabelFile)", "read alike")


# ---------------------------------------------------------------------------------- COCO results


@st.composite
def results_files(draw):
    """A ground truth's images and a results file for them, with what makes it refused: by
    pycocotools too, or by momaviz's stated rules (``refuse``)."""
    images = [{"id": i, "file_name": f"{i:06d}.jpg", "width": draw(st.integers(4, 24)),
               "height": draw(st.integers(4, 24))} for i in draw(st.lists(st.integers(1, 999), min_size=1, max_size=3, unique=True))]  # fmt: skip
    with_box = draw(st.sampled_from(["all", "all", "none", "some"]))
    with_mask = draw(st.sampled_from(["all", "all", "none", "some"]))
    if with_box == "none" and with_mask == "none":
        with_box = "all"
    refuse: list[str] = []
    entries = []
    for k in range(draw(st.integers(1, 6))):
        im = draw(st.sampled_from(images))
        e: dict = {
            "image_id": im["id"],
            "category_id": draw(st.integers(1, 4)),
            "score": draw(st.floats(0, 1)),
        }
        if draw(st.integers(0, 29)) == 0:
            e["image_id"] = 1000 + k
            refuse.append("an image the ground truth does not list")
        if draw(st.integers(0, 29)) == 0:
            e["category_id"] = draw(st.sampled_from([0, 5]))
            refuse.append("a class id outside the taxonomy")
        box = with_box == "all" or (with_box == "some" and k % 2 == 0)
        mask = with_mask == "all" or (with_mask == "some" and k % 2 == 1)
        if not box and not mask:
            refuse.append("an entry with neither box nor mask")
        if box:
            e["bbox"] = [draw(st.integers(-4, 30)) / 2 for _ in range(2)] + [
                draw(st.integers(0, 40)) / 2 for _ in range(2)
            ]
            if draw(st.integers(0, 29)) == 0:
                e["bbox"][2] = -1.0
                refuse.append("a negative width")
        if mask:
            h, w = im["height"], im["width"]
            if draw(st.integers(0, 29)) == 0:
                h += 1
                refuse.append("a mask of another size than its image")
            m = np.zeros((h, w), np.uint8, order="F")
            y0, x0 = draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))
            m[y0 : y0 + draw(st.integers(0, h)), x0 : x0 + draw(st.integers(0, w))] = 1
            e["segmentation"] = {"size": [h, w], "counts": mask_utils.encode(m)["counts"].decode()}
        entries.append(e)
    if with_box == "some" and len(entries) > 1:
        refuse.append("some entries without a box")
    if with_mask == "some" and len(entries) > 1:
        refuse.append("some entries without a mask")
    return images, entries, refuse


@SETTINGS
@given(case=results_files())
def test_coco_results_are_read_as_pycocotools_loadres_reads_them(case):
    images, entries, refuse = case
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        ann_dir = root / S.value / "annotations"
        ann_dir.mkdir(parents=True)
        for c in CATEGORIES:
            doc = {"images": images, "annotations": [], "categories": taxonomy.coco_categories(c)}
            (ann_dir / f"{c.value}.json").write_text(json.dumps(doc))
        (root / "r.json").write_text(json.dumps(entries))
        try:
            coco = _pycocotools(ann_dir / "objects.json")
            with contextlib.redirect_stdout(io.StringIO()):
                theirs = coco.loadRes(str(root / "r.json"))
            their_anns = [theirs.anns[i + 1] for i in range(len(entries))]
            their_masks = [
                theirs.annToMask(a) if "segmentation" in entries[i] else None
                for i, a in enumerate(their_anns)
            ]
            refused_by_them = False
        except Exception:
            refused_by_them = True
        try:
            ours = read_results(
                root / "r.json", GroundTruthHeads(root).get(S, OBJ), S, OBJ, match_by="image_id"
            )
        except PredictionsError as e:
            one_line(e)
            assert refused_by_them or refuse, f"refused what pycocotools reads: {e}"
            ref.count(
                "COCO results (pycocotools)",
                "refused by both" if refused_by_them else "refused: malformed or two ways",
            )
            return
        assert not refuse, f"read a file with {refuse}"
        assert not refused_by_them, "read what pycocotools refuses"
        assert len(ours) == len(their_anns)
        for r, a, m in zip(ours, their_anns, their_masks, strict=True):
            assert (r.image_id, r.category_id) == (a["image_id"], a["category_id"]) and r.score == a["score"]
            assert np.allclose(result_box_xywh(r), a["bbox"])
            if m is not None:
                assert r.segmentation is not None
                assert (mask_utils.decode(rle_for_pycocotools(r.segmentation)) == m).all()
    ref.count("COCO results (pycocotools)", "read alike")


# ------------------------------------------------------------------------- COCO import, renumbered


@st.composite
def coco_sources(draw):
    """A COCO file as another tool writes it for the image files beside it: image ids that may be zero
    or negative (an import renumbers them 1..), named categories with gaps, polygons."""
    ids = draw(st.lists(st.integers(-5, 40), min_size=1, max_size=3, unique=True))
    images = [{"id": i, "file_name": f"p{k}.png", "width": draw(st.integers(8, 24)), "height": draw(st.integers(8, 24))}
              for k, i in enumerate(ids)]  # fmt: skip
    cat_ids = draw(st.lists(st.integers(-3, 30), min_size=4, max_size=4, unique=True))
    cats = [
        {"id": i, "name": spell(n, draw(st.integers(0, 3)))}
        for i, n in zip(cat_ids, CLASSES[OBJ], strict=True)
    ]
    anns = []
    for k in range(draw(st.integers(0, 4))):
        im = draw(st.sampled_from(images))
        w, h = im["width"], im["height"]
        pts = [
            float(draw(st.integers(0, 4 * (w if j % 2 == 0 else h)))) / 4
            for j in range(2 * draw(st.integers(3, 5)))
        ]
        assume(polygon_area(np.reshape(pts, (-1, 2))) > 0)
        anns.append({"id": k + 1, "image_id": im["id"], "category_id": draw(st.sampled_from(cat_ids)),
                     "segmentation": [pts], "iscrowd": 0})  # fmt: skip
    return {"images": images, "annotations": anns, "categories": cats}


@settings(SETTINGS, max_examples=max(EXAMPLES // 4, 1))
@given(data=coco_sources())
def test_imported_coco_files_keep_what_pycocotools_reads_under_the_renumbered_ids(data):
    """``import coco`` of a file with ids under 1: every annotation pycocotools reads of the source
    is in the dataset on the image the recorded map names, with its class, size and mask."""
    with tempfile.TemporaryDirectory() as d:
        src = Path(d) / "src"
        src.mkdir()
        for im in data["images"]:
            Image.fromarray(np.zeros((im["height"], im["width"], 3), np.uint8)).save(src / im["file_name"])
        (src / "a.json").write_text(json.dumps(data))
        import_coco(Path(d) / "ds", [SplitSource(S, [src / "a.json"], src)])
        manifest = json.loads((Path(d) / "ds" / "dataset.json").read_text())
        renum = manifest["import"]["left_out"].get("renumbered_image_ids", {}).get(S.value)
        new_id = (
            {int(k): v for k, v in renum.items()} if renum else {i["id"]: i["id"] for i in data["images"]}
        )
        assert (renum is not None) == any(i["id"] < 1 for i in data["images"])
        split = load_split(Path(d) / "ds", S)
        coco = _pycocotools(src / "a.json")
        recs = split.by_id()
        got = Counter()
        for rec in split.images:
            for inst in rec.of(OBJ):
                got[
                    (
                        rec.id,
                        inst.class_id,
                        mask_utils.decode(polygons_to_rle(inst.polygons, rec.height, rec.width)).tobytes(),
                    )
                ] += 1
        want = Counter()
        for a in coco.dataset["annotations"]:
            im = coco.imgs[a["image_id"]]
            rec = recs[new_id[a["image_id"]]]
            assert (rec.file_name, rec.width, rec.height) == (im["file_name"], im["width"], im["height"])
            cls = taxonomy.find_class(coco.cats[a["category_id"]]["name"], OBJ)[1]
            want[(rec.id, cls, coco.annToMask(a).tobytes())] += 1
        assert got == want
    ref.count("COCO import, renumbered ids (pycocotools)", "read alike")
