import json

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CATEGORIES, CLASSES, COLORS, EVAL_SPLITS, Split
from momaviz.pipelines import evaluate_dir
from momaviz.predictions.oracle import write_oracle_predictions
from momaviz.predictions.store import load_predictions
from momaviz.record.evaluation import record_evaluation
from momaviz.record.style import LABEL_TEXT, SWATCH_RING, label_color
from momaviz.record.view import record_view
from momaviz.scoring.matching import match_splits

from ..conftest import assert_one_line_error, run_cli


def _content(path):
    """Every chunk's data without Rerun's time-based row ids, in a stable order."""
    out = []
    for ch in RrdReader(path).store().stream().to_chunks():
        rb = ch.to_record_batch()
        keep = [n for n in rb.schema.names if n != "rerun.controls.RowId"]
        t = pa.Table.from_batches([rb]).select(keep)
        out.append((ch.entity_path, t.to_pylist().__repr__()))
    return sorted(out)


def _summary(path):
    return RrdReader(path).store().summary()


def _blueprint_text(path) -> str:
    """Every value of the embedded blueprint (view names, origins, tab names) as one string."""
    r = RrdReader(path)
    out = []
    for ch in r.stream(store=r.blueprints()[0]).to_chunks():
        rb = ch.to_record_batch()
        out += [repr(rb.column(n).to_pylist()) for n in rb.schema.names if ":" in n]  # components only
    return "\n".join(out)


def _column(path, entity, column):
    """One component column of ``entity``, one list entry per logged row in timeline order (an
    empty list for a row that did not log the component; static rows only where they hold it)."""
    rows = []
    for ch in RrdReader(path).store().stream().filter(content=entity).to_chunks():
        rb = ch.to_record_batch()
        if "image" not in rb.schema.names and column not in rb.schema.names:
            continue  # a static row of other components (an entity's radii, draw order)
        t = rb.column("image").to_pylist() if "image" in rb.schema.names else [None] * rb.num_rows
        v = rb.column(column).to_pylist() if column in rb.schema.names else [[]] * rb.num_rows
        rows += [(-1 if a is None else a, b or []) for a, b in zip(t, v, strict=True)]
    return [b for _, b in sorted(rows, key=lambda r: r[0])]


def _static(path, entity, column):
    """(entity, value) of the static rows of exactly ``entity`` holding ``column``."""
    out = []
    for ch in RrdReader(path).store().stream().filter(content=entity).to_chunks():
        rb = ch.to_record_batch()
        if ch.entity_path == entity and ch.is_static and column in rb.schema.names:
            out += [(entity, v) for v in rb.column(column).to_pylist()]
    return out


def _rows(path, entity):
    """Rows of ``entity`` on the image timeline (its static row, if any, not counted)."""
    chunks = RrdReader(path).store().stream().filter(content=entity).to_chunks()
    return sum(ch.num_rows for ch in chunks if "image" in ch.to_record_batch().schema.names)


def test_view_recording_has_images_layers_and_blueprint(tiny_root, tmp_path):
    out = tmp_path / "v.rrd"
    code, stdout, err = run_cli(
        "view", tiny_root, "--split", "val-s1", "--split", "Test-I", "--limit", "4", "-o", out
    )
    assert code == 0, err
    assert "rerun" in stdout
    summary = _summary(out)
    assert "/ rows=1 static=True timelines=[] cols=['AnnotationContext:context']" in summary  # one context
    for c in CATEGORIES:
        assert f"/{c.value}/gt/boxes" in summary and f"/fill/{c.value}/gt" in summary
        assert f"/{c.value} rows" not in summary  # no context of its own
    for line in summary.splitlines():  # columns no row needs are not sent (no labels without --check)
        if "/gt/boxes" in line:
            assert "Boxes2D:labels" not in line and "Boxes2D:colors" not in line, line
            assert "detail" not in line, line
        if line.startswith(("/image", "/fill/")):
            assert "media_type" not in line, line  # the viewer reads JPEG / PNG from the bytes
        if line.startswith("/fill/"):
            assert "draw_order" not in line, line  # the default order of encoded images: over /image
    assert {v for row in _column(out, "/image", "EncodedImage:draw_order") for v in row} == {-20.0}
    assert _rows(out, "/image") == 8  # 4 images of each of the two splits on one timeline
    assert _rows(out, "/fill/objects/gt") == 8
    # ... but show_labels is, off: else the viewer would draw the class names of up to 30 boxes
    assert {v for row in _column(out, "/objects/gt/boxes", "Boxes2D:show_labels") for v in row} == {False}
    assert len(RrdReader(out).blueprints()) == 1
    # class ids: the taxonomy's, 1-based, made unique across categories (100 * category index + id)
    import re

    recs = {
        (s.display, r.file_name): r
        for s in (Split.VAL_S1, Split.TEST_I)
        for r in load_split(tiny_root, s).images
    }
    shown = [
        recs[re.search(r"\*\*(\S+)\*\* `(\S+)`", t[0]).groups()]
        for t in _column(out, "/info", "TextDocument:text")
    ]
    for k, c in enumerate(CATEGORIES):  # frame by frame (the images in the recording's order)
        rows = _column(out, f"/{c.value}/gt/boxes", "Boxes2D:class_ids")
        assert [list(row) for row in rows] == [[100 * k + i.class_id + 1 for i in r.of(c)] for r in shown]
    (context,) = [v for _, v in _static(out, "/", "AnnotationContext:context")]
    named = {e["class_id"]: e["class_description"]["info"]["label"] for e in context[0]}
    assert named[1] == CLASSES[CATEGORIES[0]][0] and named[201] == CLASSES[CATEGORIES[2]][0]
    assert not list(tmp_path.glob(".v.rrd*"))


def test_view_recording_content_is_deterministic(tiny_root, tmp_path):
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    record_view(a, [load_split(tiny_root, Split.TEST_S)], limit=3)
    record_view(b, [load_split(tiny_root, Split.TEST_S)], limit=3)
    assert _content(a) == _content(b)


def test_view_check_logs_findings(tiny_copy, tmp_path):
    (tiny_copy / "val-s1" / "images" / "000001.jpg").unlink()
    out = tmp_path / "c.rrd"
    code, stdout, err = run_cli("view", tiny_copy, "--split", "val-s1", "--limit", "2", "--check", "-o", out)
    assert code == 1, err  # as check: an error found; the recording is written all the same
    assert "1 error(s)" in stdout and out.is_file()
    text = _column(out, "/findings", "TextDocument:text")
    assert "missing_image" in repr(text)
    # the missing image's frame clears /image (the previous image does not linger); the other shows.
    # It has the findings, so it is #1: at the last frame, where the viewer opens
    cleared = {t for t, _ in _raw_rows(out, "/image", "Clear:is_recursive")}
    shown = {t for t, v in _raw_rows(out, "/image", "EncodedImage:blob") if v}
    assert cleared == {1} and shown == {0}


def _raw_rows(path, entity, column):
    """(frame, value) of every temporal row of ``entity`` in a chunk holding ``column``; the value
    as stored (None: the row does not set it, [] : it sets it to nothing)."""
    out = []
    for ch in RrdReader(path).store().stream().filter(content=entity).to_chunks():
        rb = ch.to_record_batch()
        if "image" in rb.schema.names and column in rb.schema.names:
            out += zip(rb.column("image").to_pylist(), rb.column(column).to_pylist(), strict=True)
    return sorted(out, key=lambda r: r[0])


def _drawn(path, entity, row=0):
    """The boxes of ``entity``'s ``row``-th frame as (label, colour or None, radius, detail);
    "" where the entity has no such value (None colour: the class colour, from the context)."""
    frames = [t for t, _ in _raw_rows(path, entity, "Boxes2D:radii")]
    t = frames[row]
    got = {
        k: dict(_raw_rows(path, entity, k)).get(t) or []
        for k in ("Boxes2D:labels", "Boxes2D:colors", "detail")
    }
    radii = dict(_raw_rows(path, entity, "Boxes2D:radii"))[t]
    n = len(radii)
    return list(
        zip(
            got["Boxes2D:labels"] or [""] * n,
            [_rgba(v) for v in got["Boxes2D:colors"]] or [None] * n,
            radii,
            got["detail"] or [""] * n,
            strict=True,
        )
    )


def test_a_row_without_labels_or_colours_does_not_inherit_the_previous_ones(tmp_path):
    """The viewer reads each component at its latest time: once an entity has had labels, colours
    or details, a later row without them (frame 2) must say "none" rather than leave them
    out, or it would show the previous row's; and ``show_labels`` off, since an empty list of labels
    would show the class names. Before any row has them (frame 0), they are not sent at all."""
    import numpy as np
    import rerun.blueprint as rrb

    from momaviz.record.frames import Frames
    from momaviz.record.layout import Boxes, Layer
    from momaviz.record.save import new_recording, save

    def boxes(n, colors, labels, details=None):
        xyxy = np.tile(np.array([[1, 1, 5, 5]], np.float32), (n, 1))
        return Boxes(
            "objects/gt/boxes", xyxy, np.ones(n, np.uint16), np.ones(n, np.float32), colors, labels, details
        )

    out = tmp_path / "rows.rrd"
    frames_in = [
        boxes(1, None, None),
        boxes(2, np.array([[255, 0, 255]] * 2, np.uint8), ["FP 0.40", ""], ["0.40", "0.93"]),
        boxes(3, None, None),
        boxes(0, None, None),
    ]

    def fill(rec, rows: Frames) -> None:
        for t, b in enumerate(frames_in):
            rows.image(t, None, f"frame {t}")
            rows.layer(t, Layer("objects/gt", None, b), None)
            rows.next_frame()
            if t == 0:
                rows.flush()  # frame 0 in a chunk of its own, before any labels

    save(out, new_recording("test", "rows"), rrb.Blueprint(), fill)
    labels = _raw_rows(out, "/objects/gt/boxes", "Boxes2D:labels")
    assert labels == [(1, ["FP 0.40", ""]), (2, []), (3, [])]  # frame 0's chunk has no labels column
    show = _raw_rows(out, "/objects/gt/boxes", "Boxes2D:show_labels")
    assert show == [(0, [False]), (1, [True]), (2, [False]), (3, [False])]  # always said
    colors = _raw_rows(out, "/objects/gt/boxes", "Boxes2D:colors")
    assert [(t, len(c)) for t, c in colors] == [(1, 2), (2, 0), (3, 0)]
    assert _raw_rows(out, "/objects/gt/boxes", "detail") == [(1, ["0.40", "0.93"]), (2, []), (3, [])]
    assert [len(v) for _, v in _raw_rows(out, "/objects/gt/boxes", "Boxes2D:centers")] == [1, 2, 3, 0]
    assert [t for t, _ in _raw_rows(out, "/fill/objects/gt", "Clear:is_recursive")] == [0, 1, 2, 3]


def test_recording_painted_in_processes_equals_painted_in_line(tiny_root, tmp_path, monkeypatch):
    """Long recordings paint their fills in worker processes (``painters.workers_for``): same content."""
    import os

    from momaviz.record import painters

    assert painters.workers_for(None) == 0 and painters.workers_for(painters.PARALLEL_MIN - 1) == 0  # in line
    assert painters.workers_for(painters.PARALLEL_MIN) == min(os.cpu_count() or 1, 4)
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    record_view(a, [load_split(tiny_root, s) for s in (Split.VAL_S1, Split.TEST_I)], limit=4)
    monkeypatch.setattr(painters, "workers_for", lambda n: 2)
    record_view(b, [load_split(tiny_root, s) for s in (Split.VAL_S1, Split.TEST_I)], limit=4)
    assert _content(a) == _content(b)


def _rgba(packed: int) -> tuple[int, int, int]:
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def _grid_cells(path, entity):
    """The plot cells of a grid entity, by title: (its curves as (label, colour), its key
    rows top to bottom as (text, stroke colour)). A cell is found by its frame (a closed 5-point
    strip), its title as the text centred above it, a key row as a 2-point stroke right of the
    plot with the nearest text right of it (and a little above: a label hangs below its point)."""
    import numpy as np

    from momaviz.record.plots import KEY_GAP, PLOT

    texts = _column(path, entity, "Points2D:labels")[0]
    pos = np.array(_column(path, entity, "Points2D:positions")[0], np.float64)
    strips = [np.array(s, np.float64) for s in _column(path, entity, "LineStrips2D:strips")[0]]
    tags = _column(path, entity, "LineStrips2D:labels")[0]
    colors = [_rgba(v) for v in _column(path, entity, "LineStrips2D:colors")[0]]
    cells = {}
    for f in strips:
        if len(f) != 5 or not np.allclose(f[2] - f[0], (PLOT, PLOT)):
            continue
        ox, oy = f[0]
        above = [i for i, (x, y) in enumerate(pos) if abs(x - ox - PLOT / 2) < 1e-3 and oy - 40 < y < oy]
        title = texts[max(above, key=lambda i: pos[i][1])]
        curves = [
            (t, c)
            for s, t, c in zip(strips, tags, colors, strict=True)
            if t and abs(s[0][0] - ox) < 1e-3 and oy - 1e-3 <= s[0][1] <= oy + PLOT + 1e-3
        ]
        key = []
        for s, t, c in zip(strips, tags, colors, strict=True):
            if (
                t
                or len(s) != 2
                or abs(s[0][0] - ox - PLOT - KEY_GAP) > 1e-3
                or not oy <= s[0][1] <= oy + PLOT
            ):
                continue
            # its text hangs below its point, placed a little above the stroke
            right = [
                i
                for i, (x, y) in enumerate(pos)
                if s[1][0] < x < s[1][0] + 150 and s[0][1] - 20 < y <= s[0][1]
            ]
            key.append((s[0][1], texts[min(right, key=lambda i: (round(pos[i][0], 3), -pos[i][1]))], c))
        cells[title] = (curves, [(t, c) for _, t, c in sorted(key)])
    return cells


def _png(path, entity, row=0):
    import io

    import numpy as np
    from PIL import Image

    blob = _column(path, entity, "EncodedImage:blob")[row][0]
    return np.asarray(Image.open(io.BytesIO(bytes(blob))).convert("RGBA"))


def test_view_fills_legend_and_instance_counts(tiny_root, tmp_path):
    import json

    import numpy as np

    from momaviz.data.geometry import rasterize
    from momaviz.data.taxonomy import CLASSES, COLORS
    from momaviz.record import fills
    from momaviz.record.style import Code

    out = tmp_path / "v.rrd"
    code, _, err = run_cli("view", tiny_root, "--split", "val-s1,test-i", "--limit", "3", "-o", out)
    assert code == 0, err
    # the fill of the first image covers its objects' polygons, in their class colours
    img = load_split(tiny_root, Split.VAL_S1).images[0]
    im = _png(out, "/fill/objects/gt")
    k = fills.scale_for(img.width, img.height)
    w, h = fills.canvas_size(img.width, img.height, k)
    assert im.shape == (h, w, 4)
    # a small image's fills are at its own resolution, and /fill's transform at its frame says so
    assert k == 1.0 and _column(out, "/fill", "Transform3D:scale")[0] == [[1.0, 1.0, 1.0]]
    ref = np.zeros((h, w), bool)
    for inst in img.of(CATEGORIES[0]):
        ref |= rasterize([p * k for p in inst.polygons], h, w).astype(bool)
    drawn = im[..., 3] > 0
    assert (drawn & ref).sum() / (drawn | ref).sum() > 0.9
    palette = {tuple(c) for c in COLORS[CATEGORIES[0]]}
    assert {tuple(v) for v in im[drawn][:, :3]} <= palette | {
        tuple(np.round(np.mean([a, b], 0)).astype(int)) for a in palette for b in palette
    }  # class colours, or the mean of two where instances overlap
    # the legend, logged with the count bars (one entity), names every class (and no TP/FP code
    # without an evaluation) right of the bars' grid
    from momaviz.record.plots import CELL, LEGEND_GAP

    names = _column(out, "/counts", "Points2D:labels")[0]
    points = _column(out, "/counts", "Points2D:positions")[0]
    legend = {t for t, (x, _) in zip(names, points, strict=True) if x == 2 * CELL + LEGEND_GAP}
    for c in CATEGORIES:
        assert set(CLASSES[c]) <= legend
    assert Code.FP.value not in names
    # the class colours' legend beside the images too (one colour stands for a class in each
    # category), without the problem style: no finding to explain
    beside = _static(out, "/legend", "Points2D:labels")[0][1]
    assert Code.PROBLEM.value not in beside and all(set(CLASSES[c]) <= set(beside) for c in CATEGORIES)
    # bars: per split and category, one per class with instances, horizontal and solid (an outline thicker
    # than the box it rings is high), the class named left of its row in the first
    # column (so twice in the labels with the legend's), its count in the COCO file after it
    n_swatches = sum(len(v) for v in CLASSES.values())
    halves = _column(out, "/counts", "Boxes2D:half_sizes")[0][: -2 * n_swatches]
    radii = _column(out, "/counts", "Boxes2D:radii")[0][: -2 * n_swatches]
    assert all(hx > hy and r > hy for (hx, hy), r in zip(halves, radii, strict=True))
    for c in CATEGORIES:
        assert all(names.count(n) == 2 for n in CLASSES[c])
    colors = [_rgba(v)[:3] for v in _column(out, "/counts", "Boxes2D:colors")[0]]
    assert colors[-n_swatches:] == [tuple(c) for cat in CATEGORIES for c in COLORS[cat]]
    assert set(colors[-2 * n_swatches : -n_swatches]) == {SWATCH_RING}
    assert {_rgba(v)[:3] for v in _column(out, "/counts", "Points2D:colors")[0]} == {LABEL_TEXT}
    expect, bar_colors = [], []
    for c in CATEGORIES:
        for s in ("val-s1", "test-i"):
            coco = json.loads((tiny_root / s / "annotations" / f"{c.value}.json").read_text())
            n = [0] * len(CLASSES[c])
            for a in coco["annotations"]:
                if not a.get("iscrowd"):
                    n[a["category_id"] - 1] += 1
            expect += ["0"] + [str(v) for v in n]  # the x axis's 0 tick, then the bars' counts
            bar_colors += [tuple(COLORS[c][i]) for i, v in enumerate(n) if v]
    assert colors[: -2 * n_swatches] == bar_colors  # a bar for each class with instances, none for 0
    assert [t for t in names if t.isdigit()] == expect  # the grid's only numeric labels
    bp = _blueprint_text(out)
    assert "'/counts'" in bp and "Instances per class" in bp and "BarChartView" not in bp
    assert "'legend'" in bp


def test_view_check_draws_problems_in_the_problem_style(tiny_copy, tmp_path):
    import json

    from momaviz.data.taxonomy import COLORS
    from momaviz.record.style import Code

    f = tiny_copy / "val-s1" / "annotations" / "objects.json"
    coco = json.loads(f.read_text())
    first = coco["annotations"][0]
    first["bbox"] = [first["bbox"][0], first["bbox"][1], 10000.0, first["bbox"][3]]  # past the border
    f.write_text(json.dumps(coco))
    out = tmp_path / "c.rrd"
    run_cli("view", tiny_copy, "--split", "val-s1", "--limit", "2", "--check", "-o", out)
    drawn = []  # (label, colour, radius) of every box, frame by frame
    rows = {
        k: dict(_raw_rows(out, "/objects/gt/boxes", f"Boxes2D:{k}")) for k in ("labels", "colors", "radii")
    }
    for t, rad in rows["radii"].items():
        colours = [_rgba(v) for v in rows["colors"].get(t) or []] or [None] * len(rad)  # none: the context's
        drawn += zip(rows["labels"].get(t) or [""] * len(rad), colours, rad, strict=True)
    moved = [t for row in _column(out, "/objects/gt/labels", "Points2D:labels") for t in row]
    heavy = {(c, r) for t, c, r in drawn if r == -2.0}
    assert heavy == {(Code.PROBLEM.color, -2.0)}  # magenta, 2 UI points
    assert [t for t, _, _ in drawn if t] + moved  # its finding said (on the box, or under it on one line)
    quiet = {(c, r) for t, c, r in drawn if r != -2.0}
    assert quiet and quiet <= {(c, -1.0) for c in [None, *map(tuple, COLORS[CATEGORIES[0]])]}  # class colours
    assert Code.PROBLEM.value in _column(out, "/legend", "Points2D:labels")[0]  # beside the images
    assert Code.PROBLEM.value not in _column(out, "/counts", "Points2D:labels")[0]
    assert "'legend'" in _blueprint_text(out)


def test_eval_recording_has_gt_pred_pr_curves_and_tables(tiny_root, tmp_path):
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {s: load_split(tiny_root, s) for s in EVAL_SPLITS})
    out = tmp_path / "e.rrd"
    code, stdout, err = run_cli(
        "eval", tiny_root, "--predictions", pred, "-o", tmp_path / "r.json", "--rrd", out, "--rrd-limit", "2"
    )
    assert code == 0, err
    summary = _summary(out)
    for c in CATEGORIES:
        for part in ("gt/boxes", "pred/boxes"):
            assert f"/{c.value}/{part}" in summary, part
        assert f"/{c.value}/gt/errors" not in summary  # errors are boxes of the same entity
        assert f"/fill/{c.value}/pred" in summary
    assert _rows(out, "/image") == 8
    assert "/tables rows=1 static=True" in summary
    tables = repr(_column(out, "/tables", "TextDocument:text"))
    assert "Table 4.1" in tables and "MAD-Net (thesis)" in tables and "Average mAP" in tables
    # one PR line per (split, category, class with ground truth), 101 points each, labelled with the AP
    doc = json.loads((tmp_path / "r.json").read_text())
    strips = _column(out, "/pr/bbox", "LineStrips2D:strips")[0]
    tagged = _column(out, "/pr/bbox", "LineStrips2D:labels")[0]  # the frames' and grid lines' are ""
    labels = [t for t in tagged if t]
    lines = [s for s, t in zip(strips, tagged, strict=True) if t]
    n = sum(
        sum(v is not None for v in doc["splits"][s.value][c.value]["bbox"]["ap"].values())
        for s in EVAL_SPLITS
        for c in CATEGORIES
    )
    assert len(labels) == n and all(1 <= len(s) <= 102 for s in lines)
    ap = doc["splits"]["val-s1"]["objects"]["bbox"]["ap"]["bottle"]
    assert f"bottle AP {ap:.3f}" in labels  # in the details: the curves' labels are not drawn
    # a curve is drawn up to the last recall with precision above 0, then straight down: COCO's 0s
    # beyond the recall reached are not drawn along the axis (every class's tail piled up there)
    p = np.array(doc["splits"]["val-s1"]["objects"]["bbox"]["precision"]["bottle"])
    k = int(np.flatnonzero(p > 0)[-1]) + 1
    line = np.array(lines[labels.index(f"bottle AP {ap:.3f}")])
    assert len(line) == (k + 1 if k < 101 else 101)
    np.testing.assert_allclose(line[:k, 1], 100 - 100 * p[:k], atol=1e-3)  # y down, 0..100 a plot
    if k < 101:
        assert line[-1, 1] == pytest.approx(100) and line[-1, 0] == pytest.approx(line[k - 1, 0])
    assert _column(out, "/pr/bbox", "LineStrips2D:show_labels")[0] == [False]
    # each cell's key: the APs of its curves in class order, each after a stroke of its curve's colour
    from momaviz.data.taxonomy import COLORS

    cells = _grid_cells(out, "/pr/bbox")
    assert len(cells) == len(CATEGORIES) * len(EVAL_SPLITS)
    for s in EVAL_SPLITS:
        for c in CATEGORIES:
            curves, key = cells[f"{c.value} {s.display}"]
            aps = doc["splits"][s.value][c.value]["bbox"]["ap"]
            want = [
                (f"{n} {aps[n]:.3f}", COLORS[c][i]) for i, n in enumerate(CLASSES[c]) if aps[n] is not None
            ]  # the key names its classes
            assert key == want and [col for _, col in curves] == [col for _, col in want]
    # the class colours' legend right of the grid: every class named
    names = set(_column(out, "/pr/bbox", "Points2D:labels")[0])
    assert all(set(CLASSES[c]) <= names for c in CATEGORIES)


def _planted(tiny_root):
    """Val-S1 objects predicted from the ground truth, with on the first image that has three
    objects or more (index ``p``): the first instance missed, the second found by its box but with a
    wrong mask, and one false positive. Returns (data, predictions, p)."""
    import numpy as np
    from pycocotools import mask as mask_utils

    from momaviz.data.geometry import polygons_to_rle
    from momaviz.data.taxonomy import Category
    from momaviz.predictions.detections import Result, Rle
    from momaviz.predictions.store import Predictions

    data = load_split(tiny_root, Split.VAL_S1)
    p = next(k for k, img in enumerate(data.images) if len(img.of(Category.OBJECTS)) >= 3)
    out = []
    for k, img in enumerate(data.images):
        for j, g in enumerate(img.of(Category.OBJECTS)):
            if k == p and j == 0:
                continue
            rle = polygons_to_rle(g.polygons, img.height, img.width)
            if k == p and j == 1:
                m = np.zeros((img.height, img.width), np.uint8, order="F")
                x, y = int(g.bbox_xywh[0]), int(g.bbox_xywh[1])
                m[y : y + 2, x : x + 2] = 1
                rle = mask_utils.encode(m)
            seg = Rle(size=[img.height, img.width], counts=rle["counts"].decode())
            out.append(Result(img.id, g.class_id + 1, 0.9, list(g.bbox_xywh), seg))
        if k == p:
            m = np.zeros((img.height, img.width), np.uint8, order="F")
            m[0:6, 0:6] = 1
            seg = Rle(size=[img.height, img.width], counts=mask_utils.encode(m)["counts"].decode())
            out.append(Result(img.id, 1, 0.7, [0.0, 0.0, 6.0, 6.0], seg))
    return data, Predictions(entries={(Split.VAL_S1, Category.OBJECTS): out}), p


def test_match_counts_box_and_mask_errors_apart(tiny_root):
    from momaviz.data.taxonomy import Category

    data, preds, p = _planted(tiny_root)
    sm = match_splits([data], preds, 0.5, None)[0]
    img = data.images[p]
    n = sum(not g.iscrowd for g in img.of(Category.OBJECTS))
    m = sm.matches[(img.id, Category.OBJECTS)]
    assert m.errors("bbox") == (n - 1, 1, 1)
    assert m.errors("segm") == (n - 2, 2, 2)
    assert sm.matches[(data.images[p + 1].id, Category.OBJECTS)].errors("segm")[1:] == (0, 0)


def test_worst_first_and_errors_only(tiny_root):
    from momaviz.data.taxonomy import Category
    from momaviz.scoring.protocol import Order

    data, preds, p = _planted(tiny_root)
    objs = (Category.OBJECTS,)
    ids = [i.id for i in match_splits([data], preds, 0.5, 3, Order.WORST, objs)[0].images]
    assert ids[0] == data.images[p].id and len(ids) == 3
    only = match_splits([data], preds, 0.5, None, Order.ID, objs, errors_only=True)[0].images
    assert [i.id for i in only] == [data.images[p].id]
    # all three categories summed: the others have no predictions, so every image has errors;
    # the order is by the count, most first, ties in file order
    sm = match_splits([data], preds, 0.5, None, Order.WORST)[0]
    from momaviz.scoring.matching import image_errors

    errs = [image_errors(sm, i, CATEGORIES) for i in sm.images]
    assert errs == sorted(errs, reverse=True)


def test_eval_recording_codes_tp_fp_fn_by_box_and_by_mask(tiny_root, tmp_path):
    from momaviz.data.taxonomy import Category
    from momaviz.record.style import Code
    from momaviz.scoring.protocol import Order

    data, preds, p = _planted(tiny_root)
    doc = evaluate_dir(tiny_root, "x", tmp_path, splits=(Split.VAL_S1,), categories=())  # scores unused here
    matches = match_splits([data], preds, 0.5, 2, Order.WORST, (Category.OBJECTS,))
    out = tmp_path / "e.rrd"
    record_evaluation(out, doc, matches, "# tables", 2)

    def said(layer: str, boxes: list) -> list[str]:  # on the box, or (a point label) under it on one line
        moved = _column(out, f"/objects/{layer}/labels", "Points2D:labels")
        return [t for t, *_ in boxes if t] + (list(moved[0]) if moved else [])

    gt = _drawn(out, "/objects/gt/boxes")
    missed = [(c, r) for _, c, r, _ in gt if r == -2.0]  # the news, labelled with its class as FPs are
    assert missed == [(Code.FN.color, -2.0)]
    (fn,) = said("gt", gt)
    assert fn.startswith("FN ") and fn[3:] in CLASSES[Category.OBJECTS]
    assert {(c, r) for _, c, r, _ in gt if r != -2.0} == {(Code.TP.color, -1.0)}  # quiet, unlabelled
    pred = _drawn(out, "/objects/pred/boxes")
    assert [(c, r) for _, c, r, _ in pred if r == -2.0] == [(Code.FP.color, -2.0)]
    assert said("pred", pred) == ["FP bottle 0.70"]  # what it says
    assert pred[-1][1] == Code.FP.color  # labelled boxes last: drawn on top
    quiet = [(c, d) for _, c, r, d in pred if r != -2.0]
    assert {c for c, _ in quiet} == {Code.TP.color}
    assert sum(d.endswith("(mask FP)") for _, d in quiet) == 1  # box TP, mask FP: said in its details
    assert all(d.startswith("0.90") for _, d in quiet)  # every prediction's score in its details
    im = _png(out, "/fill/objects/pred")
    opaque = {tuple(v) for v in im[im[..., 3] == 255][:, :3]}
    assert Code.FP.color in opaque and Code.TP.color in opaque  # mask outlines by the mask match
    gt = _png(out, "/fill/objects/gt")
    assert Code.FN.color in {tuple(v) for v in gt[gt[..., 3] == 255][:, :3]}
    info = _column(out, "/info", "TextDocument:text")[0][0]
    n = sum(not g.iscrowd for g in data.images[p].of(Category.OBJECTS))
    assert f"| objects | {n} | {n - 1}/1/1 | {n - 2}/2/2 |" in info
    legend = _column(out, "/legend", "Points2D:labels")[0]
    assert [Code.TP.value, Code.FP.value, Code.FN.value] == legend[:3]
    assert "'legend'" in _blueprint_text(out)
    # swatches: a grey frame each (white and black show on either theme), then the colours; the
    # names in the grey that reads on both themes' label backgrounds
    swatch = [_rgba(v)[:3] for v in _column(out, "/legend", "Boxes2D:colors")[0]]
    k = len(swatch) // 2
    assert set(swatch[:k]) == {SWATCH_RING}
    assert swatch[k : k + 3] == [Code.TP.color, Code.FP.color, Code.FN.color]
    assert {_rgba(v)[:3] for v in _column(out, "/legend", "Points2D:colors")[0]} == {LABEL_TEXT}


def _contrast(a: tuple[int, int, int], b: tuple[int, int, int]) -> float:
    """WCAG contrast ratio of two sRGB colours."""

    def lum(c: tuple[int, int, int]) -> float:
        v = [x / 255 for x in c]
        v = [x / 12.92 if x <= 0.04045 else ((x + 0.055) / 1.055) ** 2.4 for x in v]
        return 0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2]

    hi, lo = sorted((lum(a), lum(b)), reverse=True)
    return (hi + 0.05) / (lo + 0.05)


def test_label_text_reads_on_both_viewer_themes():
    # the viewer's label background, read from screenshots of its light and dark themes
    for background in ((239, 239, 239), (28, 28, 28)):
        assert _contrast(LABEL_TEXT, background) > 3.8
    assert _contrast(SWATCH_RING, (255, 255, 255)) > 3 and _contrast(SWATCH_RING, (0, 0, 0)) > 3
    # a label drawn in a class colour (detect, analyze) takes the colour's readable shade
    for c in {c for cols in COLORS.values() for c in cols}:
        shade = label_color(c)
        for background in ((239, 239, 239), (28, 28, 28)):
            assert _contrast(shade, background) >= 3, (c, shade, background)
        if all(_contrast(c, bg) >= 3 for bg in ((239, 239, 239), (28, 28, 28))):
            assert shade == c  # a colour that reads already is kept
        else:  # same hue: the channels keep their order
            assert np.argsort(shade, kind="stable").tolist() == np.argsort(c, kind="stable").tolist()


def test_eval_recording_library_entry_is_deterministic(tiny_root, tmp_path):
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {s: load_split(tiny_root, s) for s in (Split.VAL_S1,)})
    doc = evaluate_dir(tiny_root, "x", pred, splits=(Split.VAL_S1,))
    preds = load_predictions(tiny_root, pred, (Split.VAL_S1,), CATEGORIES)
    matches = match_splits([load_split(tiny_root, Split.VAL_S1)], preds, 0.5, 2)
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    for p in (a, b):
        record_evaluation(p, doc, matches, "# tables", 2)
    assert _content(a) == _content(b)


@pytest.mark.parametrize("args", [["--limit", "0"], ["--split", "val-s7"]])
def test_view_bad_arguments(tiny_root, tmp_path, args):
    code, _, err = run_cli("view", tiny_root, *args, "-o", tmp_path / "x.rrd")
    assert_one_line_error(code, err, 2)
    assert not (tmp_path / "x.rrd").exists()


def test_a_label_without_room_is_not_drawn_and_leads_the_details():
    from dataclasses import replace

    from momaviz.data.taxonomy import Category
    from momaviz.record.layout import SHOWN_RADIUS, Drawn, ImageGrid, Place, make_layer
    from momaviz.record.layout import label_room as room
    from momaviz.record.style import Code

    def label_room(*a):
        return [p is not Place.NONE for p in room(*a)]

    same = (0.0, 0.0, 10.0, 10.0)
    far = (200.0, 0.0, 210.0, 10.0)
    assert label_room([(same, "FP 0.90"), (same, "FP 0.80"), (far, "FP 0.70")], 1.0) == [True, False, True]
    low = (0.0, 0.0, 10.0, 40.0)  # its label 30 px lower: clear at 1 screen px per image px (18 px high)
    assert label_room([(same, "FN"), (low, "FN")], 1.0) == [True, True]
    assert label_room([(same, "FN"), (low, "FN")], 0.5) == [True, False]  # zoomed out: they would touch
    # the viewer wraps a label to its box's width (60 px at least): two lines under a narrow box
    narrow, below = (0.0, 0.0, 40.0, 10.0), (0.0, 0.0, 40.0, 35.0)
    assert label_room([(narrow, "unknown_category"), (below, "FN")], 1.0) == [True, False]
    wide, wide_below = (0.0, 0.0, 200.0, 10.0), (0.0, 0.0, 200.0, 35.0)
    assert label_room([(wide, "unknown_category"), (wide_below, "FN")], 1.0) == [True, True]
    mid = (100.0, 0.0, 110.0, 10.0)  # clear of the image's sides (a label there: next test)
    items = [
        Drawn(0, mid, None, Code.FP, Code.FP, "0.90", "FP 0.90"),
        Drawn(0, mid, None, Code.FP, Code.FP, "0.80", "FP 0.80"),
        Drawn(1, far, None, Code.TP, Code.TP, "0.95"),
    ]
    b = make_layer("objects/pred", Category.OBJECTS, 300, 100, items, scale=1.0).boxes
    assert b.labels == ["", "FP 0.90", ""]  # the quiet TP first, then the coded ones (drawn on top)
    assert b.details == ["0.95", "0.90", "FP 0.80"]  # the hidden label leads its details
    assert b.radii.tolist() == [1.0, SHOWN_RADIUS, SHOWN_RADIUS]  # still heavier: it is an error
    assert make_layer("o", Category.OBJECTS, 300, 100, items).boxes.labels[1:] == ["FP 0.90", "FP 0.80"]
    # the higher rank (a prediction's score) keeps its label, whatever the order given
    low_first = [replace(items[1], rank=0.8), replace(items[0], rank=0.9)]
    b = make_layer("objects/pred", Category.OBJECTS, 300, 100, low_first, scale=1.0).boxes
    assert b.labels == ["", "FP 0.90"] and b.details == ["FP 0.80", "0.90"]
    # eval's image views: 640 x 276 px each in a 1600 x 1000 viewer
    assert ImageGrid(6, 2, (4, 1)).scale(480, 270) == pytest.approx(276 / 270)
    assert ImageGrid(6, 2, (4, 1)).scale(1920, 270) == pytest.approx(640 / 1920)


def test_a_label_that_would_cross_a_side_or_wrap_long_goes_under_its_box_on_one_line():
    """Centred under a box at the image's left edge, a label would be cut by the view; wrapped to
    a narrow box, a long one would stand five lines high: both go under the box on one line (a
    point label), kept inside the image's width."""
    from momaviz.data.taxonomy import Category
    from momaviz.record.layout import LABEL_GAP_PX, Drawn, Place, label_px, label_room, make_layer
    from momaviz.record.style import Code

    edge, narrow = (0.0, 0.0, 10.0, 10.0), (150.0, 50.0, 160.0, 60.0)
    long = "#1 region_outside_objects: precision_disk"
    assert label_room([(edge, "FP cup 0.71"), (narrow, long)], 1.0, 100, 300) == [Place.UNDER, Place.UNDER]
    assert label_room([(edge, "FP cup 0.71")], 1.0, 100) == [Place.BELOW]  # no width given: as before
    items = [
        Drawn(0, edge, None, Code.FP, Code.FP, "", "FP cup 0.71"),
        Drawn(0, narrow, None, Code.FP, Code.FP, "", long),
    ]
    b = make_layer("objects/pred", Category.OBJECTS, 300, 100, items, scale=1.0).boxes
    assert b.labels is None or not any(b.labels)  # none left to the viewer's wrapping
    (t0, (x0, y0), _), (t1, (x1, y1), _) = b.moved
    half = (label_px("FP cup 0.71") + LABEL_GAP_PX) / 2
    assert t0 == "FP cup 0.71" and x0 == pytest.approx(half) and y0 > 10 - 3  # under the box, inside
    assert t1 == long and x1 == pytest.approx(155.0) and y1 > 60 - 3


def test_a_label_that_would_hang_below_the_image_is_drawn_above_or_inside_its_box():
    """The viewer draws a box's label under it; under a box at the image's bottom edge that is past
    the image (cut off by the panel, seen): it goes above the box, or inside it where the box also
    reaches the top, as text at a point (``Boxes.moved``), in the box's colour."""
    from momaviz.data.taxonomy import Category
    from momaviz.record.layout import LABEL_GAP_PX, LABEL_PX, Drawn, Place, label_px, label_room, make_layer
    from momaviz.record.style import Code

    bottom, tall, free = (10.0, 60.0, 50.0, 98.0), (60.0, 2.0, 90.0, 99.0), (10.0, 5.0, 50.0, 15.0)
    assert label_room([(bottom, "FN"), (tall, "FN"), (free, "FN")], 1.0, 100) == [
        Place.ABOVE, Place.INSIDE, Place.BELOW
    ]  # fmt: skip
    assert label_room([(bottom, "FN")], 1.0) == [Place.BELOW]  # no height given: as the viewer does
    # a moved label still competes for room: one above the bottom box clashes with one under ``up``
    up = (10.0, 20.0, 50.0, 40.0)
    assert label_room([(up, "FN"), (bottom, "FN")], 1.0, 100) == [Place.BELOW, Place.NONE]
    items = [
        Drawn(0, bottom, None, Code.FN, Code.FN, "", "FN"),
        Drawn(1, tall, None, Code.FP, Code.FP, "0.7", "FP cup 0.70"),
        Drawn(2, free, None, Code.TP, Code.TP, "0.9"),
    ]
    b = make_layer("objects/gt", Category.OBJECTS, 100, 100, items, scale=1.0).boxes
    assert b.labels is None  # neither hangs under its box
    assert b.label_path == "objects/gt/labels"
    (t0, (x0, y0), c0), (t1, (x1, y1), c1) = b.moved
    one = LABEL_PX + LABEL_GAP_PX
    assert (t0, x0) == ("FN", 30.0) and y0 < bottom[1] - one  # its label ends above the box's top
    # inside, at the bottom, moved left so as not to cross the image's right side
    half = (label_px("FP cup 0.70") + LABEL_GAP_PX) / 2
    assert (t1, x1) == ("FP cup 0.70", pytest.approx(100 - half)) and tall[3] - one - 5 < y1 < tall[3] - one
    assert c0 == Code.FN.color and c1 == Code.FP.color


@pytest.mark.parametrize("command", ["eval", "compare"])
def test_a_ranked_recording_opens_on_its_first_image(tiny_root, oracle_dir, tmp_path, command):
    """The viewer opens a recording on its timeline's last frame: in worst (and disagree) order the
    image with the most errors is logged there, the rest going back in time in rank order."""
    import re

    out = tmp_path / "r.rrd"
    if command == "eval":
        args = ["eval", tiny_root, "--predictions", oracle_dir, "-o", tmp_path / "r.json", "--rrd", out,
                "--rrd-order", "worst", "--split", "val-s1,test-i"]  # fmt: skip
    else:
        args = ["compare", tiny_root, "--predictions", oracle_dir, "--predictions", oracle_dir, "--name", "a",
                "--name", "b", "--order", "worst", "--split", "val-s1,test-i", "-o", out]  # fmt: skip
    code, _, err = run_cli(*args)
    assert code == 0, err
    texts = [t[0] for t in _column(out, "/info", "TextDocument:text")]  # timeline order
    ranks = [int(re.search(r"\*\*#(\d+) of", t).group(1)) for t in texts]
    assert ranks == list(range(len(texts), 0, -1))  # the last frame, where the viewer opens, is #1
    if command == "eval":
        errors = [int(re.search(r"\*\*(\d+) errors?\*\*", t).group(1)) for t in texts]
        n_val = len(json.loads((tiny_root / "val-s1/annotations/objects.json").read_text())["images"])
        first = errors[-n_val:]  # Val-S1's images, worst at the end
        assert first == sorted(first) and errors[-1] == max(first)
    code, _, err = run_cli("eval", tiny_root, "--predictions", oracle_dir, "-o", tmp_path / "i.json",
                           "--rrd", tmp_path / "i.rrd", "--split", "val-s1")  # fmt: skip
    assert code == 0, err
    assert "**#" not in repr(_column(tmp_path / "i.rrd", "/info", "TextDocument:text"))  # id order: as it was


def test_fills_leave_the_photo_recognisable(tiny_root):
    """A filled pixel changes, on average over the images, by at most ``FILL_CHANGE_BOUND`` (of 255,
    a channel): the ground truth's and a model's panels show the same photo (at the former opacity,
    0.45, the mean was about 39 and a yellow hammer looked brown). Outlines stay opaque."""
    from PIL import Image

    from momaviz.record import fills
    from momaviz.record.layout import drawn_from_instance, make_layer
    from momaviz.record.style import gt_path

    data = load_split(tiny_root, Split.VAL_S1)
    changes = []
    for img in data.images:
        photo = np.asarray(Image.open(data.image_path(img)).convert("RGB"))
        for c in CATEGORIES:
            drawn = [drawn_from_instance(c, i, img.width, img.height) for i in img.of(c)]
            png = fills.render(make_layer(gt_path(c), c, img.width, img.height, drawn).fill)
            if png is not None:
                changes.append(fills.colour_change(photo, png))
    assert len(changes) >= 6
    assert 5 < np.mean(changes) <= fills.FILL_CHANGE_BOUND  # visible, and not a different photo


def _image_view_bounds(path) -> dict[str, dict]:
    """Each 2D view of the embedded blueprint that shows an image: its name and visual bounds (None:
    the viewer fits the view to what it holds)."""
    r = RrdReader(path)
    views: dict[str, dict] = {}
    for ch in r.stream(store=r.blueprints()[0]).to_chunks():
        rb = ch.to_record_batch()
        path_ = ch.entity_path
        vid = path_.split("/")[2] if path_.startswith("/view/") else None
        if vid is None:
            continue
        v = views.setdefault(vid, {})
        for n in rb.schema.names:
            if n in ("ViewBlueprint:display_name", "ViewContents:query", "VisualBounds2D:range"):
                v[n] = (
                    rb.column(n).to_pylist()[0][0]
                    if n != "ViewContents:query"
                    else rb.column(n).to_pylist()[0]
                )
    return {
        v["ViewBlueprint:display_name"]: v.get("VisualBounds2D:range")
        for v in views.values()
        if any(q.endswith("image") for q in v.get("ViewContents:query", []))
    }


@pytest.mark.parametrize("command", ["eval", "compare", "view", "audit", "analyze"])
def test_every_image_view_of_a_recording_frames_the_image_alike(tiny_root, oracle_dir, tmp_path, command):
    """Ground truth, each model's panel, analyze's and audit's: the same visual bounds, the images'
    own (0 .. width, 0 .. height), whatever labels and boxes are drawn on each (the viewer fits a
    view without them to its contents, labels above boxes and boxes past the border included)."""
    out = tmp_path / "r.rrd"
    args = {
        "eval": ["eval", tiny_root, "--predictions", oracle_dir, "-o", tmp_path / "r.json", "--rrd", out],
        "compare": ["compare", tiny_root, "--predictions", oracle_dir, "--predictions", oracle_dir,
                    "--name", "a", "--name", "b", "-o", out],
        "view": ["view", tiny_root, "-o", out],
        "audit": ["audit", tiny_root, "--predictions", oracle_dir, "-o", tmp_path / "a.json", "--rrd", out],
        "analyze": ["analyze", tiny_root, "--predictions", oracle_dir, "-o", tmp_path / "a.json", "--rrd", out],
    }[command]  # fmt: skip
    code, _, err = run_cli(*args, "--split", "val-s1")
    assert code == 0, err
    images = json.loads((tiny_root / "val-s1/annotations/objects.json").read_text())["images"]
    want = {
        "x_range": [0.0, max(i["width"] for i in images)],
        "y_range": [0.0, max(i["height"] for i in images)],
    }
    bounds = _image_view_bounds(out)
    assert len(bounds) >= (2 if command in ("audit", "analyze") else 3), bounds
    assert all(b == want for b in bounds.values()), bounds


@pytest.mark.parametrize("check", [False, True])
def test_view_opens_on_the_image_with_the_most_to_see(tiny_copy, tmp_path, check):
    """``view`` orders its images by instances (with ``--check``: findings), most first, and the
    viewer opens on the first (the timeline's last frame); each panel says the rule."""
    import re

    if check:  # two findings on one image, one on another
        p = tiny_copy / "val-s1/annotations/objects.json"
        doc = json.loads(p.read_text())
        for a in doc["annotations"][:2] + [
            next(a for a in doc["annotations"] if a["image_id"] != doc["annotations"][0]["image_id"])
        ]:
            a["bbox"] = [a["bbox"][0], a["bbox"][1], a["bbox"][2] + 9999, a["bbox"][3]]  # past the border
        p.write_text(json.dumps(doc))
    out = tmp_path / "v.rrd"
    code, _, err = run_cli("view", tiny_copy, "--split", "val-s1", "-o", out, *(["--check"] if check else []))
    assert code == 0, err
    texts = [t[0] for t in _column(out, "/info", "TextDocument:text")]
    what = "findings" if check else "instances"
    ranks = [
        int(re.match(rf"\*\*#(\d+) of {len(texts)}\*\* by {what}, most first", t).group(1)) for t in texts
    ]
    assert ranks == list(range(len(texts), 0, -1))
    if check:
        seen = [t.count("- **") for t in texts]
    else:
        seen = [
            sum(int(n) for n in re.findall(r"(?:objects|grasp_types|task_regions): (\d+)", t)) for t in texts
        ]
    assert seen == sorted(seen) and seen[-1] == max(seen) and seen[-1] > seen[0]


def test_showcase_order_opens_on_the_best_matched_image_with_an_error(tiny_root):
    """Every object found on every image but one, where a spurious box is added: that image, with
    the most instances of those that have an error, is first; the others follow in file order.
    With the errors on two images of different match shares, the higher share wins."""
    from momaviz.data.taxonomy import Category
    from momaviz.predictions.detections import Result
    from momaviz.predictions.store import Predictions
    from momaviz.scoring.matching import SHOWCASE_MIN_OBJECTS
    from momaviz.scoring.protocol import Order

    data, preds, p = _planted(tiny_root)
    objs = (Category.OBJECTS,)
    (sm,) = match_splits([data], preds, 0.5, 4, Order.SHOWCASE, objs)
    rest = [i.id for i in data.images if i.id != data.images[p].id][:3]
    n_p = sum(not g.iscrowd for g in data.images[p].of(Category.OBJECTS))
    assert n_p >= SHOWCASE_MIN_OBJECTS
    assert [i.id for i in sm.images] == [data.images[p].id, *rest]
    # a second image with one box dropped and a spurious one: a lower share than p's when it has
    # fewer instances; the share TP / (TP + FP + FN) decides, not the error count
    entries = list(preds.entries[(Split.VAL_S1, Category.OBJECTS)])
    many = max(
        (i for i in range(len(data.images)) if i != p), key=lambda i: len(data.images[i].of(Category.OBJECTS))
    )
    q = data.images[many]
    q_results = [r for r in entries if r.image_id == q.id]
    spurious = Result(q.id, 1, 0.95, [0.0, 0.0, 3.0, 3.0], q_results[0].segmentation)
    worse = Predictions(entries={(Split.VAL_S1, Category.OBJECTS): [*entries, spurious]})
    (sm2,) = match_splits([data], worse, 0.5, None, Order.SHOWCASE, objs)
    shares = {}
    for img in (data.images[p], q):
        tp, fp, fn = sm2.matches[(img.id, Category.OBJECTS)].errors("bbox")
        objects = sum(not g.iscrowd for g in img.of(Category.OBJECTS))
        shares[img.id] = (objects >= SHOWCASE_MIN_OBJECTS, tp / (tp + fp + fn), tp + fn)
    assert sm2.images[0].id == max(shares, key=lambda k: shares[k])
