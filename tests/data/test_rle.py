import subprocess
import sys

import numpy as np
from pycocotools import mask as mask_util

from momaviz.data.rle import rle_runs, rle_runs_flat


def _mask_from_runs(runs: np.ndarray, h: int, w: int) -> np.ndarray:
    """COCO's column-major runs (0s first) back to an (h, w) mask."""
    flat = np.repeat(np.arange(len(runs)) % 2, runs).astype(np.uint8)
    return flat.reshape(w, h).T


def test_runs_decode_to_pycocotools_masks():
    rng = np.random.default_rng(0)
    masks, strings = [], []
    for h, w in ((1, 1), (7, 5), (64, 48), (33, 90)):
        m = np.asfortranarray((rng.random((h, w)) < rng.random()).astype(np.uint8))
        masks.append(m)
        strings.append(mask_util.encode(m)["counts"])
    strings.append(mask_util.encode(np.asfortranarray(np.ones((300, 400), np.uint8)))["counts"])  # long runs
    masks.append(np.ones((300, 400), np.uint8))
    cat, per = rle_runs_flat(strings)
    assert per.sum() == len(cat)
    for m, s, runs in zip(masks, strings, np.split(cat, np.cumsum(per)[:-1]), strict=True):
        assert np.array_equal(runs, rle_runs(s))
        assert np.array_equal(
            _mask_from_runs(runs, *m.shape), mask_util.decode({"size": list(m.shape), "counts": s})
        )


def test_empty_strings_decode_to_no_runs():
    cat, per = rle_runs_flat([b"", ""])
    assert cat.size == 0 and per.tolist() == [0, 0]


def test_painting_processes_import_no_validator_and_no_pil():
    # the fill painter starts in every painting process: it must stay light (numpy and OpenCV)
    code = "import sys, momaviz.record.painters; print(sorted(m for m in ('PIL', 'msgspec', 'momaviz.data.validate') if m in sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    ).stdout
    assert out.strip() == "[]"
