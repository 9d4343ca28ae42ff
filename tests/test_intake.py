"""What comes in is read as the tool that wrote it reads it, or refused in one line (issue 42's cases):
phone photos upright, YOLO ``names`` as Ultralytics reads them, partly named or doubly listed
categories, ids an import renumbered, and the classes a ``--class-names`` list lacks."""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageOps

from momaviz.analysis.document import read_analysis_file
from momaviz.data import upright
from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CATEGORIES, Category, Split
from momaviz.inference.detect import iter_frames
from momaviz.predictions.class_names import read_class_names
from momaviz.predictions.oracle import write_oracle_predictions
from momaviz.predictions.store import ReadRules, load_predictions
from momaviz.scoring.matching import match_splits
from momaviz.scoring.results import load_results_file

from .conftest import assert_one_line_error, run_cli

S = Split.VAL_S1
OBJ = Category.OBJECTS
RED = (220, 30, 30)


def phone_photo(path: Path, orientation: int, w: int = 64, h: int = 96) -> tuple[int, int, int, int]:
    """A JPEG whose *upright* view is ``w`` x ``h`` with a red block, stored turned as a phone stores
    it (pixels of the sensor, EXIF ``orientation``); returns the block's upright x0, y0, x1, y1."""
    up = np.full((h, w, 3), 90, np.uint8)
    box = (w // 5, h // 4, w // 5 + w // 2, h // 4 + h // 2)
    up[box[1] : box[3], box[0] : box[2]] = RED
    inverse = {6: Image.Transpose.ROTATE_90, 8: Image.Transpose.ROTATE_270, 3: Image.Transpose.ROTATE_180}
    stored = Image.fromarray(up).transpose(inverse[orientation])
    exif = stored.getexif()
    exif[upright.ORIENTATION_TAG] = orientation
    stored.save(path, "JPEG", quality=95, exif=exif.tobytes())
    with Image.open(path) as im:  # what every annotation tool shows: the block where it was drawn
        assert np.abs(np.asarray(ImageOps.exif_transpose(im)).astype(int) - up).mean() < 4
    return box


def labelme_file(json_path: Path, image: Path, box: tuple[int, int, int, int], size: tuple[int, int]) -> None:
    """A LabelMe file as LabelMe writes it for an opened photo: sizes and points upright."""
    x0, y0, x1, y1 = box
    json_path.write_text(json.dumps({
        "version": "5.5.0", "flags": {}, "imagePath": image.name, "imageData": None,
        "imageWidth": size[0], "imageHeight": size[1],
        "shapes": [{"label": "cup", "points": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]], "group_id": None,
                    "shape_type": "polygon", "flags": {}}],
    }))  # fmt: skip


@pytest.mark.parametrize("orientation", [6, 8])
def test_a_phone_photo_annotated_in_labelme_imports_upright(tmp_path, orientation):
    src = tmp_path / "photos"
    src.mkdir()
    box = phone_photo(src / "phone.jpg", orientation)
    labelme_file(src / "phone.json", src / "phone.jpg", box, (64, 96))
    code, out, err = run_cli("import", "labelme", tmp_path / "ds", src, "--split", "test-i")
    assert code == 0, err
    assert "stored 1 photos upright" in out
    stored = tmp_path / "ds" / "test-i" / "images" / "phone.jpg"
    assert upright.orientation(stored) is upright.Orientation.NORMAL  # no tag left to apply twice
    with Image.open(stored) as im:
        assert im.size == (64, 96)
        pixels = np.asarray(im.convert("RGB")).astype(int)
    data = load_split(tmp_path / "ds", Split.TEST_I)
    rec = data.images[0]
    assert (rec.width, rec.height) == (64, 96)
    x, y, w, h = rec.of(OBJ)[0].bbox_xywh
    inside = pixels[int(y) + 2 : int(y + h) - 2, int(x) + 2 : int(x + w) - 2]
    assert np.abs(inside - RED).max() < 40  # the polygon lies on the red block
    code, _, err = run_cli("check", tmp_path / "ds")
    assert code == 0, err
    manifest = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert manifest["import"]["left_out"]["turned_upright"] == {"test-i": 1}


def test_the_phone_photo_goes_through_view_and_eval_upright(tmp_path):
    src = tmp_path / "photos"
    src.mkdir()
    box = phone_photo(src / "phone.jpg", 6)
    labelme_file(src / "phone.json", src / "phone.jpg", box, (64, 96))
    assert run_cli("import", "labelme", tmp_path / "ds", src, "--split", "test-i")[0] == 0
    data = load_split(tmp_path / "ds", Split.TEST_I)
    write_oracle_predictions(
        tmp_path / "pred", {Split.TEST_I: data}, miss=0, swap=0, false_pos=0, score_range=(0.9, 1)
    )
    code, _, err = run_cli("eval", tmp_path / "ds", "--predictions", tmp_path / "pred", "--split", "test-i",
                           "--category", "objects", "-o", tmp_path / "r.json", "--rrd", tmp_path / "e.rrd")  # fmt: skip
    assert code == 0, err
    doc = load_results_file(tmp_path / "r.json")
    assert doc.block(Split.TEST_I, OBJ, "bbox").ap["cup"] > 0.99
    code, _, err = run_cli("view", tmp_path / "ds", "--split", "test-i", "-o", tmp_path / "v.rrd")
    assert code == 0, err


def test_a_dataset_read_in_place_uses_the_photo_upright(tmp_path):
    """A MOMA dataset laid out by hand with a turned photo: sizes, pixels and what a recording is
    given are upright; a file that gives the stored size is told apart."""
    ds = tmp_path / "ds"
    img_dir = ds / "test-i" / "images"
    img_dir.mkdir(parents=True)
    box = phone_photo(img_dir / "p.jpg", 6)
    rgb = upright.read_rgb(img_dir / "p.jpg")
    assert rgb.shape == (96, 64, 3)
    assert np.abs(rgb[box[1] + 3, box[0] + 3].astype(int) - RED).max() < 40
    shown = upright.display_bytes((img_dir / "p.jpg").read_bytes(), img_dir / "p.jpg")
    assert upright.orientation_of_bytes(shown) is upright.Orientation.NORMAL
    with Image.open(io.BytesIO(shown)) as im:
        assert im.size == (64, 96)
    x0, y0, x1, y1 = box
    poly = [x0, y0, x1, y0, x1, y1, x0, y1]
    for c in CATEGORIES:
        anns = [{"id": 1, "image_id": 1, "category_id": 2, "segmentation": [poly], "area": float((x1 - x0) * (y1 - y0)),
                 "bbox": [x0, y0, x1 - x0, y1 - y0], "iscrowd": 0}] if c is OBJ else []  # fmt: skip
        (ds / "test-i" / "annotations").mkdir(exist_ok=True)
        (ds / "test-i" / "annotations" / f"{c.value}.json").write_text(json.dumps({
            "images": [{"id": 1, "file_name": "p.jpg", "width": 96, "height": 64}],  # the stored size
            "annotations": anns, "categories": [],
        }))  # fmt: skip
    code, out, err = run_cli("check", ds)
    assert code != 0
    assert "the stored size of a photo whose EXIF orientation 6 shows it 64x96" in out + err


def test_import_coco_tells_a_file_sized_in_the_stored_frame(tmp_path):
    (tmp_path / "img").mkdir()
    phone_photo(tmp_path / "img" / "p.jpg", 8)
    coco = {"images": [{"id": 1, "file_name": "p.jpg", "width": 96, "height": 64}], "annotations": [],
            "categories": [{"id": 1, "name": "cup"}]}  # fmt: skip
    (tmp_path / "a.json").write_text(json.dumps(coco))
    code, _, err = run_cli(
        "import", "coco", tmp_path / "ds", "--split", "test-i", tmp_path / "a.json", tmp_path / "img"
    )
    assert_one_line_error(code, err, 2, "a.json", "images[0] (p.jpg)", "EXIF orientation 8 shows it 64x96")
    assert not (tmp_path / "ds").exists()
    coco["images"][0] |= {"width": 64, "height": 96}  # sized upright: the photo is stored upright
    (tmp_path / "a.json").write_text(json.dumps(coco))
    code, _, err = run_cli(
        "import", "coco", tmp_path / "ds", "--split", "test-i", tmp_path / "a.json", tmp_path / "img"
    )
    assert code == 0, err
    with Image.open(tmp_path / "ds" / "test-i" / "images" / "p.jpg") as im:
        assert im.size == (64, 96)


# --------------------------------------------------------------------------------------- YOLO names


def yolo_set(root: Path, names: str, lines: list[str], photo_orientation: int | None = None) -> Path:
    (root / "images" / "val").mkdir(parents=True)
    (root / "labels" / "val").mkdir(parents=True)
    if photo_orientation is None:
        Image.fromarray(np.full((64, 96, 3), 90, np.uint8)).save(root / "images" / "val" / "a.jpg")
    else:
        phone_photo(root / "images" / "val" / "a.jpg", photo_orientation)
    (root / "labels" / "val" / "a.txt").write_text("\n".join(lines) + "\n")
    (root / "data.yaml").write_text(f"path: {root}\nval: images/val\nnames: {names}\n")
    return root / "data.yaml"


def test_yolo_names_with_a_gap_are_refused_as_ultralytics_refuses_them(tmp_path):
    y = yolo_set(tmp_path / "y", "{0: bottle, 2: cup, 3: hammer}", ["2 0.1 0.1 0.5 0.1 0.5 0.5"])
    code, _, err = run_cli("import", "yolo", tmp_path / "ds", "--data", y, "--category", "objects")
    assert_one_line_error(code, err, 2, "data.yaml", "class 1 has no name")
    assert not (tmp_path / "ds").exists()


def test_yolo_names_with_quoted_keys_are_read_by_number(tmp_path):
    names = {str(i): f"other{i}" for i in range(12)} | {"2": "bottle", "10": "hammer"}
    text = "{" + ", ".join(f"'{k}': {v}" for k, v in names.items()) + "}"
    y = yolo_set(tmp_path / "y", text, ["10 0.1 0.1 0.5 0.1 0.5 0.5", "2 0.6 0.6 0.9 0.6 0.9 0.9"])
    code, _, err = run_cli("import", "yolo", tmp_path / "ds", "--data", y, "--category", "objects",
                           "--other-classes", "drop")  # fmt: skip
    assert code == 0, err
    got = sorted(i.class_id for i in load_split(tmp_path / "ds", S).images[0].of(OBJ))
    assert got == [0, 2]  # bottle and hammer, not the names sorted as text
    (tmp_path / "names.yaml").write_text(f"names: {text}\n")
    table = read_class_names(tmp_path / "names.yaml", base=1).table(OBJ)
    assert table.ids[11] == 3 and table.ids[3] == 1  # '10' is hammer (3), '2' bottle (1), 1-based


def test_import_yolo_of_a_phone_photo_reads_the_labels_upright(tmp_path):
    y = yolo_set(tmp_path / "y", "[bottle, cup, hammer, knife]", ["1 0.2 0.25 0.7 0.25 0.7 0.75 0.2 0.75"], 6)
    code, _, err = run_cli("import", "yolo", tmp_path / "ds", "--data", y, "--category", "objects")
    assert code == 0, err
    rec = load_split(tmp_path / "ds", S).images[0]
    assert (rec.width, rec.height) == (64, 96)
    x, y0, w, h = rec.of(OBJ)[0].bbox_xywh
    assert (x, y0, w, h) == pytest.approx((12.8, 24.0, 32.0, 48.0))
    pixels = np.asarray(Image.open(tmp_path / "ds" / "val-s1" / "images" / "a.jpg").convert("RGB")).astype(
        int
    )
    assert np.abs(pixels[30:66, 16:40] - RED).max() < 40


def test_yolo_rows_are_read_as_ultralytics_reads_them(tmp_path):
    lines = ["\ufeff1.0 0.1 0.1 0.5 0.1 0.5 0.5", "1.0 0.1 0.1 0.5 0.1 0.5 0.5", "0 0.6 0.6 0.9 0.6 0.9 0.9"]
    y = yolo_set(tmp_path / "y", "[bottle, cup, hammer, knife]", lines)
    code, out, err = run_cli("import", "yolo", tmp_path / "ds", "--data", y, "--category", "objects")
    assert code == 0, err
    assert "left out 1 label rows that repeat another row" in out
    assert sorted(i.class_id for i in load_split(tmp_path / "ds", S).images[0].of(OBJ)) == [0, 1]
    y3 = yolo_set(tmp_path / "y3", "[bottle, cup]", ["cup 0.1 0.1 0.5 0.1 0.5 0.5"])
    code, _, err = run_cli("import", "yolo", tmp_path / "ds3", "--data", y3, "--category", "objects")
    assert_one_line_error(code, err, 2, "a.txt:1", "not a YOLO segment line")
    y2 = yolo_set(tmp_path / "y2", "[bottle, cup]", ["1 0.1 0.1 1.5 0.1 1.5 0.5"])
    code, _, err = run_cli("import", "yolo", tmp_path / "ds2", "--data", y2, "--category", "objects")
    assert_one_line_error(code, err, 2, "a.txt:1", "outside 0..1")


# --------------------------------------------------------------------------- categories, file names


def _edit_objects(root: Path, edit) -> None:
    p = root / S.value / "annotations" / "objects.json"
    d = json.loads(p.read_text())
    edit(d)
    p.write_text(json.dumps(d))


def test_a_category_without_a_name_among_named_ones_is_refused(tiny_copy, oracle_dir, tmp_path):
    def unname(d):
        d["categories"] = [{"id": 1, "name": "bottle"}, {"id": 2}, {"id": 3, "name": "hammer"},
                           {"id": 4, "name": None}]  # fmt: skip

    _edit_objects(tiny_copy, unname)
    code, out, err = run_cli("check", tiny_copy, "--split", "val-s1")
    assert code != 0 and "categories[1]: id 2 has no name while the others are named" in out + err
    code, _, err = run_cli(
        "eval", tiny_copy, "--predictions", oracle_dir, "--split", "val-s1", "-o", tmp_path / "r.json"
    )
    assert_one_line_error(code, err, 2, "objects.json", "categories[1]", "no name")
    assert not (tmp_path / "r.json").exists()


def test_a_category_id_listed_twice_is_refused(tiny_copy, oracle_dir, tmp_path):
    def twice(d):
        d["categories"] = [{"id": 1, "name": "bottle"}, {"id": 2, "name": "cup"}, {"id": 2, "name": "hammer"},
                           {"id": 4, "name": "knife"}]  # fmt: skip

    _edit_objects(tiny_copy, twice)
    code, _, err = run_cli(
        "eval", tiny_copy, "--predictions", oracle_dir, "--split", "val-s1", "-o", tmp_path / "r.json"
    )
    assert_one_line_error(code, err, 2, "categories[2]: id 2 is listed twice, as 'cup'")


def test_two_images_with_one_file_name_are_refused(tiny_copy, oracle_dir, tmp_path):
    for c in CATEGORIES:
        p = tiny_copy / S.value / "annotations" / f"{c.value}.json"
        d = json.loads(p.read_text())
        d["images"][1]["file_name"] = d["images"][0]["file_name"]
        p.write_text(json.dumps(d))
    code, _, err = run_cli(
        "eval", tiny_copy, "--predictions", oracle_dir, "--split", "val-s1", "-o", tmp_path / "r.json"
    )
    assert_one_line_error(code, err, 2, "images[1]", "one file, two images")


# ----------------------------------------------------------------------------- renumbered image ids


@pytest.fixture(scope="module")
def renumbered(tiny_root, tmp_path_factory):
    """The tiny Val-S1 imported from COCO files whose image ids start at 0 (import renumbers them
    1..), and oracle predictions keyed by the dataset's ids (``new``) and by the source's (``old``)."""
    tmp = tmp_path_factory.mktemp("renum")
    files = []
    for c in CATEGORIES:
        d = json.loads((tiny_root / S.value / "annotations" / f"{c.value}.json").read_text())
        for im in d["images"]:
            im["id"] -= 1
        for a in d["annotations"]:
            a["image_id"] -= 1
        files.append(tmp / f"{c.value}.json")
        files[-1].write_text(json.dumps(d))
    code, _, err = run_cli(
        "import",
        "coco",
        tmp / "ds",
        "--split",
        "val-s1",
        ",".join(map(str, files)),
        tiny_root / S.value / "images",
    )
    assert code == 0, err
    write_oracle_predictions(tmp / "new", {S: load_split(tmp / "ds", S)}, seed=1, miss=0)  # every image
    for c in CATEGORIES:
        entries = json.loads((tmp / "new" / S.value / f"{c.value}.json").read_text())
        for e in entries:
            e["image_id"] -= 1
        (tmp / "old" / S.value).mkdir(parents=True, exist_ok=True)
        (tmp / "old" / S.value / f"{c.value}.json").write_text(json.dumps(entries))
    return tmp


def _eval(root: Path, pred: Path, out: Path, *more: str) -> tuple[int, str]:
    code, _, err = run_cli("eval", root, "--predictions", pred, "--split", "val-s1", "--category", "objects",
                           "-o", out, *more)  # fmt: skip
    return code, err


def test_predictions_keyed_by_the_ids_before_import_are_mapped(renumbered, tmp_path):
    ds = renumbered / "ds"
    assert _eval(ds, renumbered / "new", tmp_path / "a.json") == (0, "")
    code, err = _eval(ds, renumbered / "old", tmp_path / "b.json")
    assert code == 0, err
    a, b = (load_results_file(tmp_path / n).block(S, OBJ, "bbox") for n in ("a.json", "b.json"))
    assert a.ap == b.ap and a.all > 0.5
    code, err = _eval(ds, renumbered / "old", tmp_path / "c.json", "--match-by", "source_id")
    assert code == 0, err
    assert load_results_file(tmp_path / "c.json").block(S, OBJ, "bbox").ap == a.ap


def test_ids_that_fit_both_numberings_are_refused(renumbered, tmp_path):
    part = tmp_path / "part" / S.value
    part.mkdir(parents=True)
    entries = json.loads((renumbered / "old" / S.value / "objects.json").read_text())
    (part / "objects.json").write_text(json.dumps([e for e in entries if e["image_id"] >= 1]))
    code, err = _eval(renumbered / "ds", tmp_path / "part", tmp_path / "r.json")
    assert_one_line_error(
        code, err, 1, "objects.json", "fit both", "renumbered_image_ids.val-s1", "--match-by"
    )
    assert not (tmp_path / "r.json").exists()
    code, err = _eval(renumbered / "ds", tmp_path / "part", tmp_path / "r.json", "--match-by", "source_id")
    assert code == 0, err
    code, err = _eval(renumbered / "ds", tmp_path / "part", tmp_path / "r2.json", "--match-by", "image_id")
    assert code == 1 and "differs from image" in err  # read as the dataset's ids, they land elsewhere


def test_source_ids_on_a_dataset_that_was_not_renumbered_are_refused(tiny_root, oracle_dir, tmp_path):
    code, err = _eval(tiny_root, oracle_dir, tmp_path / "r.json", "--match-by", "source_id")
    assert_one_line_error(code, err, 1, "--match-by source_id", "records none")


# ----------------------------------------------------------------- classes a class list lacks


def test_classes_a_class_list_lacks_are_left_out_of_slices_and_recordings(tiny_root, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(tiny_root / S.value, root / S.value)
    write_oracle_predictions(
        tmp_path / "pred", {S: load_split(root, S)}, seed=2, miss=0, swap=0, jitter=0, score_range=(0.9, 1)
    )
    for c in (Category.GRASP_TYPES, Category.TASK_REGIONS):
        (tmp_path / "pred" / S.value / f"{c.value}.json").unlink()
    p = tmp_path / "pred" / S.value / "objects.json"
    p.write_text(json.dumps([e for e in json.loads(p.read_text()) if e["category_id"] != 4]))  # no knife
    (tmp_path / "classes.txt").write_text("bottle\ncup\nhammer\n")
    code, _, err = run_cli("analyze", root, "--predictions", tmp_path / "pred", "--split", "val-s1",
                           "--class-names", tmp_path / "classes.txt",
                           "-o", tmp_path / "a.json")  # fmt: skip
    assert code == 0, err
    doc = read_analysis_file(tmp_path / "a.json")
    ca = doc.splits[S.value].objects
    assert ca is not None
    for kind in ca.slices.values():
        if isinstance(kind, dict):
            for per in kind.values():
                for sap in per.values():
                    assert sap.ap["knife"] is None and sap.instances["knife"] == 0
                    vals = [v for v in sap.ap.values() if v is not None]
                    assert sap.all == (pytest.approx(sum(vals) / len(vals), abs=1e-6) if vals else None)
    rules = ReadRules(class_names=read_class_names(tmp_path / "classes.txt"))
    preds = load_predictions(root, tmp_path / "pred", [S], [OBJ], rules)
    sm = match_splits([load_split(root, S)], preds, 0.5, None)[0]
    knives = sum(g.class_id == 3 for img in sm.images for g in img.of(OBJ))
    assert knives == 0  # not drawn, never missed
    assert all(
        sm.matches[(img.id, OBJ)].errors("bbox")[2] == 0 for img in sm.images
    )  # the oracle misses none


def test_a_relative_yolo_path_is_read_from_the_current_folder_as_ultralytics_does(tmp_path, monkeypatch):
    y = yolo_set(tmp_path / "y", "[bottle, cup]", ["1 0.1 0.1 0.5 0.1 0.5 0.5"])
    (tmp_path / "y" / "data.yaml").write_text("path: .\nval: images/val\nnames: [bottle, cup]\n")
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "images" / "val").mkdir(parents=True)
    monkeypatch.chdir(
        elsewhere
    )  # 'path: .' is this folder to Ultralytics, the yaml's to a reader of the file
    code, _, err = run_cli("import", "yolo", tmp_path / "ds", "--data", y, "--category", "objects")
    assert_one_line_error(code, err, 2, "data.yaml", "'path' '.' is relative and reads two ways", "absolute")
    monkeypatch.chdir(tmp_path / "y")  # from the dataset's folder both readings are one
    code, _, err = run_cli("import", "yolo", tmp_path / "ds", "--data", y, "--category", "objects")
    assert code == 0, err
    (tmp_path / "y" / "data.yaml").write_text("path: ../y\nval: images/val\nnames: [bottle, cup]\n")
    monkeypatch.chdir(tmp_path / "elsewhere" / "images")  # ../y is not there: Ultralytics looks elsewhere
    code, _, err = run_cli("import", "yolo", tmp_path / "ds2", "--data", y, "--category", "objects")
    assert_one_line_error(code, err, 2, "'path' '../y' is relative and not found from the current folder")


def test_category_ids_cannot_apply_to_a_coco_class_list(tmp_path):
    (tmp_path / "c.json").write_text(json.dumps({"categories": [{"id": 1, "name": "cup"}]}))
    with pytest.raises(Exception, match="--category-ids 0 cannot apply to a COCO class list"):
        read_class_names(tmp_path / "c.json", base=0)


@pytest.mark.parametrize("orientation", [1, 3, 6, 8])
def test_a_real_foreground_png_is_read_upright_with_its_alpha(tmp_path, orientation):
    rng = np.random.default_rng(orientation)
    im = Image.fromarray(rng.integers(0, 256, (9, 14, 4), dtype=np.uint8), "RGBA")
    exif = im.getexif()
    exif[upright.ORIENTATION_TAG] = orientation
    im.save(tmp_path / "fg.png", exif=exif.tobytes())
    with Image.open(tmp_path / "fg.png") as f:
        want = np.asarray(ImageOps.exif_transpose(f).convert("RGBA"))
    got = upright.read_rgba(tmp_path / "fg.png")
    assert got is not None and (got == want).all()
    Image.fromarray(want[..., :3]).save(tmp_path / "rgb.png")
    assert upright.read_rgba(tmp_path / "rgb.png") is None  # no alpha: not a foreground


def test_a_polygon_of_no_area_is_refused_where_it_was_written(tmp_path):
    y = yolo_set(tmp_path / "y", "[bottle, cup]", ["1 0.1 0.1 0.5 0.1 0.5 0.5", "0 0.1 0.1 0.1 0.1 0.5 0.5"])
    code, _, err = run_cli("import", "yolo", tmp_path / "ds", "--data", y, "--category", "objects")
    assert_one_line_error(code, err, 2, "a.txt:2", "zero area")
    src = tmp_path / "lm"
    src.mkdir()
    phone_photo(src / "p.jpg", 3)
    labelme_file(src / "p.json", src / "p.jpg", (10, 10, 10, 40), (64, 96))  # a rectangle of no width
    code, _, err = run_cli("import", "labelme", tmp_path / "ds2", src, "--split", "test-i")
    assert_one_line_error(code, err, 2, "p.json", "shapes[0] ('cup') encloses no area")


def test_detect_reads_a_phone_photo_upright_and_shows_it_upright(tmp_path):
    box = phone_photo(tmp_path / "p.jpg", 8)
    (frame,) = iter_frames([tmp_path / "p.jpg"])
    assert frame.rgb.shape == (96, 64, 3)  # what the model sees: the photo as it was taken
    assert np.abs(frame.rgb[box[1] + 3, box[0] + 3].astype(int) - RED).max() < 40
    assert upright.orientation_of_bytes(frame.encoded) is upright.Orientation.NORMAL
    with Image.open(io.BytesIO(frame.encoded)) as im:  # what the viewer is given
        assert im.size == (64, 96)
