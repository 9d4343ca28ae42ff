"""The fill PNGs: overlapping instances stay distinguishable, colours and opacity as documented."""

import io

import numpy as np
import pytest
from PIL import Image

from momaviz.geometry import rasterize
from momaviz.record import fills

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
        cw, ch = fills.canvas_size(w, h)
        ref = m[::2, ::2].astype(bool)[:ch, :cw]
        got = fills.rle_crop(rle, w, h)
        if got is None:
            assert not ref.any()
            continue
        crop, x0, y0 = got
        canvas = np.zeros_like(ref)
        canvas[y0 : y0 + crop.shape[0], x0 : x0 + crop.shape[1]] = crop
        assert np.array_equal(canvas, ref)
    assert np.array_equal(fills.rle_counts({"size": [2, 2], "counts": [1, 2, 1]}), [1, 2, 1])  # uncompressed


def test_batched_rle_crops_equal_one_by_one():
    """``rle_crops`` (one decode for all masks) gives each mask's ``rle_crop``: empty masks, runs
    as lists and compressed strings mixed."""
    from pycocotools import mask as mask_utils

    rng = np.random.default_rng(7)
    rles = []
    for i in range(40):
        m = np.zeros((50, 70), np.uint8)
        if i % 7:
            y0, x0 = (int(v) for v in rng.integers(0, 45, 2))
            m[y0 : y0 + int(rng.integers(1, 30)), x0 : x0 + int(rng.integers(1, 40))] = 1
        rle = mask_utils.encode(np.asfortranarray(m))
        if i % 5 == 0:
            rle = {"size": rle["size"], "counts": fills.rle_counts(rle).tolist()}
        rles.append(rle)
    batch = fills.rle_crops(rles, 70, 50)
    assert sum(b is None for b in batch) >= 5
    for rle, got in zip(rles, batch, strict=True):
        want = fills.rle_crop(rle, 70, 50)
        assert (got is None) == (want is None)
        if got is not None:
            assert np.array_equal(got[0], want[0]) and got[1:] == want[1:]
