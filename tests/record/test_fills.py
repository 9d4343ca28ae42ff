"""The fill PNGs: overlapping instances stay distinguishable, colours and opacity as documented."""

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from momaviz.data.geometry import rasterize
from momaviz.record import fills, painters

RED, BLUE, WHITE = (230, 25, 75), (0, 130, 200), (255, 255, 255)


def _rgba(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))


def _square(x0, y0, x1, y1, w=40, h=30):
    m = np.zeros((h, w), bool)
    m[y0:y1, x0:x1] = True
    return m


def test_overlap_mixes_colours_and_is_darker_and_outlines_are_opaque():
    a = fills.Stamp(_square(2, 2, 20, 20), 0, 0, RED, WHITE, 1)
    b = fills.Stamp(_square(10, 10, 30, 28), 0, 0, BLUE, WHITE, 1)
    im = _rgba(fills.paint(80, 60, [a, b]))  # the canvas is half the image: 40 x 30
    assert im.shape == (30, 40, 4)
    one = 255 * fills.FILL_ALPHA
    two = 255 * (1 - (1 - fills.FILL_ALPHA) ** 2)
    assert tuple(im[5, 5]) == (*RED, round(one))  # inside a only
    assert tuple(im[25, 25]) == (*BLUE, round(one))  # inside b only
    mix = np.round((np.array(RED) + np.array(BLUE)) / 2)
    assert tuple(im[15, 15]) == (*mix.astype(int), round(two))  # both: mean colour, darker
    assert tuple(im[2, 10]) == (*WHITE, 255)  # a's outline
    assert tuple(im[10, 25]) == (*WHITE, 255)  # b's outline, inside a's fill-free area
    assert tuple(im[0, 0]) == (0, 0, 0, 0) and tuple(im[29, 0]) == (0, 0, 0, 0)  # transparent elsewhere


def test_two_instances_of_one_class_keep_their_outlines():
    a = fills.Stamp(_square(2, 2, 20, 20), 0, 0, RED, RED, 1)
    b = fills.Stamp(_square(10, 2, 30, 20), 0, 0, RED, RED, 1)
    im = _rgba(fills.paint(80, 60, [a, b]))
    assert im[10, 10, 3] == 255 and im[10, 19, 3] == 255  # b's left edge and a's right edge drawn
    assert im[10, 15, 3] < 255  # between them: the doubled fill


def test_heavier_outline_and_crop_offsets():
    s = fills.Stamp(_square(0, 0, 10, 10, 10, 10), 5, 4, RED, (255, 0, 255), 2)
    im = _rgba(fills.paint(80, 60, [s]))
    assert tuple(im[5, 6]) == (255, 0, 255, 255)  # second pixel of a 2-px outline
    assert im[8, 8, 3] == round(255 * fills.FILL_ALPHA)  # inside, past the outline
    assert im[3, 4, 3] == 0  # left of and above the crop


def test_polygon_crop_matches_the_rasterised_polygon():
    poly = np.array([[10.0, 8.0], [70.0, 12.0], [60.0, 50.0], [14.0, 44.0]])
    m, x0, y0 = fills.polygon_crop([poly], 80, 60)
    canvas = np.zeros((30, 40), bool)
    canvas[y0 : y0 + m.shape[0], x0 : x0 + m.shape[1]] = m
    ref = rasterize([poly * fills.FILL_SCALE], 30, 40).astype(bool)
    assert (canvas & ref).sum() / (canvas | ref).sum() > 0.97


def test_rle_crop_matches_the_mask():
    from pycocotools import mask as mask_utils

    full = np.zeros((60, 80), np.uint8)
    full[10:40, 20:61] = 1
    m, x0, y0 = fills.rle_crop(mask_utils.encode(np.asfortranarray(full)), 80, 60)
    canvas = np.zeros((30, 40), bool)
    canvas[y0 : y0 + m.shape[0], x0 : x0 + m.shape[1]] = m
    assert np.array_equal(canvas, full[::2, ::2].astype(bool))
    assert fills.rle_crop(mask_utils.encode(np.zeros((60, 80), np.uint8, order="F")), 80, 60) is None


def test_empty_and_degenerate_inputs():
    assert _rgba(fills.paint(10, 10, []))[..., 3].max() == 0
    assert fills.polygon_crop([], 80, 60) is None
    assert fills.polygon_crop([np.array([[1.0, 1.0], [2.0, 2.0]])], 80, 60) is None  # two points
    assert fills.polygon_crop([np.array([[500.0, 500], [600, 500], [600, 600]])], 80, 60) is None  # outside
    with pytest.raises(ValueError, match="at most"):
        many = [fills.Stamp(_square(0, 0, 2, 2), 0, 0, (i, 0, 0), WHITE) for i in range(fills.MAX_COLORS + 1)]
        fills.paint(80, 60, many)


def _assert_crop_is(got, m, width=None, height=None):
    """``got`` (a fill-scale crop or None) is full-resolution mask ``m`` at the fill pixels of a
    ``width`` x ``height`` image (default: the mask's size)."""
    h, w = m.shape
    cw, ch = fills.canvas_size(width or w, height or h)
    want = np.zeros((ch, cw), bool)
    sub = m[::2, ::2].astype(bool)[:ch, :cw]
    want[: sub.shape[0], : sub.shape[1]] = sub
    if got is None:
        assert not want.any()
        return
    crop, x0, y0 = got
    canvas = np.zeros_like(want)
    canvas[y0 : y0 + crop.shape[0], x0 : x0 + crop.shape[1]] = crop
    assert np.array_equal(canvas, want)


@pytest.mark.parametrize("seed", range(4))
def test_rle_decoding_matches_pycocotools(seed):
    """``rle_counts`` and ``rle_crop`` against pycocotools' own decoder on random masks."""
    from pycocotools import mask as mask_utils

    rng = np.random.default_rng(seed)
    for _ in range(50):
        h, w = (int(v) for v in rng.integers(3, 120, 2))
        m = np.zeros((h, w), np.uint8)
        for _k in range(int(rng.integers(0, 5))):
            y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
            m[y0 : y0 + int(rng.integers(1, 50)), x0 : x0 + int(rng.integers(1, 50))] = 1
        rle = mask_utils.encode(np.asfortranarray(m))
        counts = fills.rle_counts(rle)
        assert counts.sum() == h * w
        flat = np.repeat(np.arange(len(counts)) % 2, counts).astype(np.uint8)
        assert np.array_equal(flat.reshape(w, h).T, m)  # column-major runs, 0s first
        _assert_crop_is(fills.rle_crop(rle, w, h), m)
    assert np.array_equal(fills.rle_counts({"size": [2, 2], "counts": [1, 2, 1]}), [1, 2, 1])  # uncompressed


def test_batched_rle_crops_match_pycocotools():
    """``rle_crops`` decodes many masks in one pass: each crop equals pycocotools' decoded mask at
    the fill pixels. Empty masks, full-height masks (runs that wrap into the next column), masks of
    two heights, run lists and compressed strings mixed."""
    from pycocotools import mask as mask_utils

    rng = np.random.default_rng(7)
    rles, masks = [], []
    for i in range(60):
        h, w = (50, 70) if i % 3 else (37, 70)
        m = np.zeros((h, w), np.uint8)
        if i % 7 == 0:
            pass  # empty
        elif i % 11 == 0:
            m[:, int(rng.integers(0, 40)) :][:, : int(rng.integers(1, 20))] = (
                1  # whole columns: wrapping runs
            )
        else:
            for _ in range(int(rng.integers(1, 4))):
                y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
                m[y0 : y0 + int(rng.integers(1, 30)), x0 : x0 + int(rng.integers(1, 40))] = 1
        rle = mask_utils.encode(np.asfortranarray(m))
        if i % 5 == 0:
            rle = {"size": rle["size"], "counts": fills.rle_counts(rle).tolist()}
        rles.append(rle)
        masks.append(m)
    batch = fills.rle_crops(rles, 70, 50)
    assert sum(b is None for b in batch) >= 8
    for rle, m, got in zip(rles, masks, batch, strict=True):
        ref = mask_utils.decode(
            rle if isinstance(rle["counts"], bytes) else mask_utils.frPyObjects(rle, *rle["size"])
        )
        assert np.array_equal(ref, m)
        _assert_crop_is(got, m, 70, 50)
    assert fills.rle_crops([], 70, 50) == []


def _reference_paint(width, height, stamps):
    """RGBA of ``stamps`` pixel by pixel, as ``paint`` documents it (independent of its keys and palette)."""
    import cv2

    cw, ch = fills.canvas_size(width, height)
    cover = np.zeros((ch, cw), int)
    classes = [[set() for _ in range(cw)] for _ in range(ch)]
    edge = np.full((ch, cw, 3), -1)
    for s in stamps:
        m = s.mask[: ch - s.y0, : cw - s.x0]
        ys, xs = np.nonzero(m)
        for y, x in zip(ys + s.y0, xs + s.x0, strict=True):
            cover[y, x] += 1
            classes[y][x].add(s.color)
        k = np.ones((2 * s.width + 1,) * 2, np.uint8)
        inner = cv2.erode(m.astype(np.uint8), k, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        ey, ex = np.nonzero(m & (inner == 0))
        edge[ey + s.y0, ex + s.x0] = s.edge
    out = np.zeros((ch, cw, 4), int)
    for y in range(ch):
        for x in range(cw):
            if edge[y, x, 0] >= 0:
                out[y, x] = (*edge[y, x], 255)
            elif cover[y, x]:
                col = np.mean(sorted(classes[y][x]), axis=0)
                out[y, x] = (*np.round(col), round(255 * (1 - (1 - fills.FILL_ALPHA) ** min(cover[y, x], 3))))
    return out


@pytest.mark.parametrize("size", [(110, 70), (600, 460)])  # a small canvas and a large one
@pytest.mark.parametrize("n_colors", [2, 7, 12])
def test_paint_equals_a_pixel_by_pixel_reference(n_colors, size):
    """Byte keys (up to 6 colours), 16-bit keys (more), 4-bit and 8-bit palettes (many mixes), the
    small canvases' and the large ones' deflate: all decode to what the documented rule gives
    pixel by pixel."""
    rng = np.random.default_rng(n_colors)
    palette = [tuple(int(v) for v in rng.integers(0, 256, 3)) for _ in range(n_colors)]
    stamps = []
    for i in range(3 * n_colors):
        h, w = (int(v) for v in rng.integers(3, 25, 2))
        m = rng.random((h, w)) < 0.8
        x0, y0 = int(rng.integers(0, 45)), int(rng.integers(0, 30))
        col = palette[i % n_colors]
        edge = [WHITE, (255, 0, 255), (0, 0, 0), col][i % 4]
        stamps.append(fills.Stamp(m, x0, y0, col, edge, 1 + i % 2))
    png = fills.paint(*size, stamps)
    assert np.array_equal(_rgba(png).astype(int), _reference_paint(*size, stamps))
    cw, ch = fills.canvas_size(*size)
    depth, color_type = png[24], png[25]  # IHDR's
    if color_type == 6:  # past 256 palette entries: RGBA
        assert depth == 8
        return
    at = png.index(b"PLTE")
    entries = int.from_bytes(png[at - 4 : at], "big") // 3
    if cw * ch <= fills.SMALL_CANVAS:
        assert depth == 8  # small: 8-bit rows (they deflate smaller)
    else:
        assert depth == (4 if entries <= 16 else 8)


def _fills_job(seed: int) -> list:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(3):
        items = []
        for i in range(5):
            x, y = (float(v) for v in rng.integers(0, 60, 2))
            poly = np.array([[x, y], [x + 30, y + 2], [x + 20, y + 25]])
            items.append(((poly,), RED if i % 2 else BLUE, WHITE, 1))
        out.append(fills.Fill(96, 64, tuple(items)) if k != 1 else None)
    return out


def test_render_stream_in_processes_equals_in_line():
    jobs = [(f"key{i}", _fills_job(i)) for i in range(12)]
    inline = list(painters.render_stream(iter(jobs), workers=0))
    parallel = list(painters.render_stream(iter(jobs), workers=2))
    assert [k for k, _ in parallel] == [k for k, _ in jobs]
    assert parallel == inline
    assert all(pngs[1] is None and pngs[0] and pngs[2] for _, pngs in inline)


def test_painting_processes_work_from_an_unguarded_script(tmp_path):
    """The painting processes are plain subprocesses: a user's script without a ``__main__`` guard
    (which ``multiprocessing``'s spawn would re-run and refuse) paints the same bytes."""
    import hashlib
    import os
    import subprocess
    import sys

    script = tmp_path / "user_script.py"
    script.write_text(
        "import hashlib\n"
        "from momaviz.record import fills, painters\n"
        "from tests.record.test_fills import _fills_job\n"
        "jobs = [(i, _fills_job(i)) for i in range(6)]\n"
        "h = hashlib.sha256()\n"
        "for _, pngs in painters.render_stream(iter(jobs), workers=2):\n"
        "    for p in pngs:\n"
        "        h.update(p or b'-')\n"
        "print(h.hexdigest())\n"
    )
    root = str(Path(fills.__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": root}
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    h = hashlib.sha256()
    for _, pngs in painters.render_stream(((i, _fills_job(i)) for i in range(6)), workers=0):
        for p in pngs:
            h.update(p or b"-")
    assert r.stdout.strip() == h.hexdigest()


def test_a_failing_painting_process_is_reported():
    many = tuple(
        ((np.array([[0.0, 0.0], [9.0, 0.0], [0.0, 9.0]]),), (i, 0, 0), WHITE, 1)
        for i in range(fills.MAX_COLORS + 1)
    )
    with pytest.raises(RuntimeError, match="fill painting failed: ValueError: fills.paint mixes at most"):
        list(painters.render_stream(iter([(0, [fills.Fill(40, 40, many)])]), workers=1))


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def test_ctrl_c_stops_the_painting_processes_quietly(tmp_path):
    """Ctrl+C (SIGINT to the terminal's process group) reaches the parent alone: it stops, its
    painting processes are killed (not left half a job to choke on), and only the parent's
    interruption is reported. Every wait is bounded: a hang fails the test, never the suite."""
    import os
    import select
    import subprocess
    import sys
    import time

    from ..conftest import as_a_terminal_job, press_ctrl_c

    script = tmp_path / "long.py"
    script.write_text(
        "import os\n"
        "from momaviz.record import fills, painters\n"
        "from tests.record.test_fills import _fills_job\n"
        "for i, _ in painters.render_stream(((i, _fills_job(i % 7)) for i in range(10**6)), workers=2):\n"
        "    if i == 20:\n"
        "        print('painting', os.getpid(), flush=True)\n"
    )
    root = str(Path(fills.__file__).resolve().parents[2])
    p = subprocess.Popen(
        [sys.executable, str(script)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": root},
        start_new_session=True,  # its own process group, as a terminal's foreground job
        preexec_fn=as_a_terminal_job,  # and Ctrl+C's default, whatever the suite was started with
    )
    try:
        ready, _, _ = select.select([p.stdout], [], [], 120)
        assert ready, "the script did not start painting within 120 s"
        assert p.stdout.readline().startswith(b"painting")
        painters = _children(p.pid)
        assert len(painters) == 2
        time.sleep(0.5)
    except BaseException:
        p.kill()
        p.wait()
        raise
    err, took = press_ctrl_c(p)
    assert p.returncode != 0
    assert err.count(b"Traceback") == 1 and b"KeyboardInterrupt" in err, err.decode()
    assert took < 10, took  # 2 s is the aim; a loaded machine gets room
    assert not [q for q in painters if Path(f"/proc/{q}").exists()]  # no painter outlives it
