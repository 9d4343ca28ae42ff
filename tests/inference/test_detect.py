"""momaviz detect: a checkpoint on a folder of photos and a video, no dataset; grasp menus."""

import re

import cv2
import msgspec
import numpy as np
import pytest
from pycocotools import mask as mask_utils

from momaviz.data.taxonomy import CLASSES, COLORS, Category
from momaviz.errors import UsageError
from momaviz.inference.detect import frame_menus, iter_frames, list_sources
from momaviz.predictions.detections import Result, Rle
from momaviz.record.analysis import NO_GRASP
from momaviz.record.style import label_color

from ..conftest import assert_one_line_error, run_cli
from ..record.test_recordings import _column, _rgba, _rows, _summary


def _res(cat_id: int, score: float, box: tuple[int, int, int, int], h: int = 60, w: int = 80) -> Result:
    m = np.zeros((h, w), np.uint8, order="F")
    x0, y0, x1, y1 = box
    m[y0:y1, x0:x1] = 1
    rle = mask_utils.encode(m)
    return Result(
        0, cat_id, score, [x0, y0, x1 - x0, y1 - y0], Rle(size=[h, w], counts=rle["counts"].decode())
    )


def test_menu_of_a_hand_made_frame():
    obj = _res(CLASSES[Category.OBJECTS].index("hammer") + 1, 0.9, (10, 10, 70, 30))
    carry = _res(CLASSES[Category.TASK_REGIONS].index("carry") + 1, 0.8, (10, 10, 40, 30))
    grasp = _res(CLASSES[Category.GRASP_TYPES].index("cylindrical") + 1, 0.5, (15, 12, 35, 28))
    far = _res(CLASSES[Category.GRASP_TYPES].index("hook") + 1, 0.9, (0, 40, 10, 60))  # off the object
    menus = frame_menus(
        {Category.OBJECTS: [obj], Category.GRASP_TYPES: [grasp, far], Category.TASK_REGIONS: [carry]}
    )
    assert len(menus) == 1 and menus[0].object == "hammer"
    assert msgspec.to_builtins(menus[0].menu) == {"carry": [{"grasp": "cylindrical", "score": 0.4}]}
    assert menus[0].bbox_xywh == [10, 10, 60, 20]
    assert frame_menus({Category.OBJECTS: [obj]})[0].menu == {}  # no grasp head: an empty menu


@pytest.fixture
def photos(tiny_root, tmp_path):
    d = tmp_path / "photos"
    d.mkdir()
    src = sorted((tiny_root / "test-i" / "images").glob("*.jpg"))[:2]
    for p in src:
        (d / p.name).write_bytes(p.read_bytes())
    img = cv2.imread(str(src[0]))
    cv2.imwrite(str(d / "c.png"), img)
    vid = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(vid), cv2.VideoWriter_fourcc(*"MJPG"), 5, (img.shape[1], img.shape[0]))
    for _ in range(5):
        w.write(img)
    w.release()
    return d, vid


def test_frames_of_folders_and_videos(photos):
    d, vid = photos
    frames = list(iter_frames(list_sources([d, vid]), every=2))
    names = [f.name for f in frames]
    assert names[:3] == [p.name for p in sorted(d.iterdir())]
    assert names[3:] == ["clip.avi#0", "clip.avi#2", "clip.avi#4"]
    assert frames[0].encoded == (d / names[0]).read_bytes()  # a JPEG is shown as it is
    assert (
        frames[2].encoded == (d / names[2]).read_bytes()
    )  # a PNG too (the viewer reads the type from the bytes)
    with pytest.raises(UsageError, match="no such file"):
        list_sources([d / "nope"])


def test_detect_command_records_all_heads_and_menus(trained, photos, tmp_path):
    d, vid = photos
    out = tmp_path / "d.rrd"
    code, stdout, err = run_cli(
        "detect", d, vid, "--checkpoint", trained, "--score", "0", "--every", "2", "-o", out
    )  # fmt: skip
    assert code == 0, err
    assert "logged 6 frames" in stdout
    summary = _summary(out)
    assert _rows(out, "/image") == 6
    for c in ("objects", "grasp_types", "task_regions"):
        assert f"/{c}/pred/boxes" in summary
    labels = _column(out, "/objects/pred/boxes", "Boxes2D:labels")
    details = _column(out, "/objects/pred/boxes", "detail")
    colors = _column(out, "/objects/pred/boxes", "Boxes2D:colors")
    moved = _column(out, "/objects/pred/labels", "Points2D:labels") or [[]] * len(labels)
    info = _column(out, "/info", "TextDocument:text")
    names = "|".join(CLASSES[Category.OBJECTS])
    menu = rf"({NO_GRASP}|\w+: [\w, ]+( \| \w+: [\w, ]+)*)"
    short = rf"#(\d+) ({names}) ([01]\.\d\d)"  # numbered as in the menu list
    rows = list(zip(labels, details, colors, moved, info, strict=True))
    drawn = hidden = numbers = 0
    for ls, ds, cs, mv, (md,) in rows:
        said = []
        for lab, det, c in zip(ls, ds, cs, strict=True):
            if re.fullmatch(r"#\d+", lab or ""):  # only its number fits: the whole label leads the details
                numbers += 1
                full, _, rest = det.partition(" | ")
                assert re.fullmatch(short, full) and full.startswith(lab + " "), det
                assert re.fullmatch(menu, rest or NO_GRASP), det
                said.append(full)
            elif lab:  # a short label on the image, the menu in the details (and in the panel)
                drawn += 1
                assert re.fullmatch(short, lab), lab
                assert re.fullmatch(menu, det), det
                cls = CLASSES[Category.OBJECTS].index(lab.split()[1])
                # in its class colour's readable shade (the label takes the box's colour)
                assert _rgba(c)[:3] == label_color(COLORS[Category.OBJECTS][cls])
                said.append(lab)
            elif det.startswith(
                "#"
            ):  # no room (it would overlap a higher-scoring one's): it leads the details
                hidden += 1
                lab, _, rest = det.partition(" | ")
                assert re.fullmatch(short, lab) and re.fullmatch(menu, rest or NO_GRASP), det
                said.append(lab)
        said += mv  # drawn above its box: under it would leave the image (its number alone, if need be)
        for lab in said:
            if re.fullmatch(r"#\d+", lab):
                assert f"**{lab} " in md
                continue
            k, name, score = re.fullmatch(short, lab).groups()
            assert f"**#{k} {name}** ({score})" in md  # the same number in the menu list
        nums = sorted({int(re.match(r"#(\d+)", t).group(1)) for t in said})  # a number drawn above its box
        assert nums == list(range(1, len(nums) + 1))  # leads its details too: counted once
    assert drawn and numbers + hidden  # --score 0 on these photos: some labels would overlap
    assert "clip.avi#4" in info[-1][0]


def test_detect_refusals(trained, tmp_path):
    code, _, err = run_cli("detect", tmp_path / "nope", "--checkpoint", trained, "-o", tmp_path / "d.rrd")
    assert_one_line_error(code, err, 2, "nope")
    (tmp_path / "x.txt").write_text("hi")
    code, _, err = run_cli("detect", tmp_path / "x.txt", "--checkpoint", trained, "-o", tmp_path / "d.rrd")
    assert_one_line_error(code, err, 2, "not an image")
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"not a jpeg")
    code, _, err = run_cli("detect", bad, "--checkpoint", trained, "-o", tmp_path / "d.rrd")
    assert_one_line_error(code, err, 2, "bad.jpg")
    assert not (tmp_path / "d.rrd").exists()


def test_photos_are_recorded_by_detections_and_open_on_the_most(trained, photos, tmp_path):
    """Photos only: the viewer opens (the timeline's last frame) on the photo with the most
    detections, the rest back in time by their count; a video keeps its frames' order (above)."""
    d, _ = photos
    out = tmp_path / "d.rrd"
    code, _, err = run_cli("detect", d, "--checkpoint", trained, "--score", "0", "-o", out)
    assert code == 0, err
    info = [t[0] for t in _column(out, "/info", "TextDocument:text")]  # timeline order
    ranks = [int(re.match(r"\*\*#(\d+) of 3\*\* by detections", t).group(1)) for t in info]
    assert ranks == [3, 2, 1]
    counts = [
        sum(int(n) for n in re.findall(r"(?:objects|grasp_types|task_regions): (\d+)", t)) for t in info
    ]
    assert counts == sorted(counts) and counts[-1] == max(counts)
