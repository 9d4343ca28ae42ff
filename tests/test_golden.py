"""Behaviour unchanged: the whole pipeline's outputs equal the golden ones (wall times and temporary
paths masked, recordings by content). See ``tests/golden_pipeline.py``.

Byte for byte, except what a trained model computes in floating point: its losses, scores and the
curves they make differ in the 7th digit between CPUs (seen: a Xeon of another generation gave
``train_loss`` 11.66868257 for 11.66868210, a PR score 0.268415 for 0.268414), and so do the sha256
of its weights and of the prediction files it writes. Those two outputs (``r_trained.json``, ``r_ckpt.json``) are
compared as JSON: floats to 1e-5 relative, the prediction files' hashes not at all; every other
value, every key and the structure exactly. Everything else is compared as text.
"""

from __future__ import annotations

import difflib
import json
import math

from .golden_pipeline import GOLDEN, run

MODEL_OUTPUTS = ("r_trained.json", "r_ckpt.json")  # what the trained model's floating point makes
REL = 1e-5


def _same(a: object, b: object, where: str = "$", key: str = "") -> str | None:
    """The first place where ``a`` and ``b`` differ beyond float rounding, else ``None``."""
    if isinstance(a, float) or isinstance(b, float):
        ok = isinstance(a, int | float) and isinstance(b, int | float)
        if ok and math.isclose(a, b, rel_tol=REL, abs_tol=REL):  # type: ignore[arg-type]
            return None
        return f"{where}: {a!r} != {b!r}"
    if key == "weights_sha256" or (key == "sha256" and where.startswith("$.provenance.predictions.")):
        return None  # hashes of what the model computed: its weights, its prediction files
    if isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b):
            return f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            d = _same(a[k], b[k], f"{where}.{k}", k)
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{where}: {len(a)} items != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = _same(x, y, f"{where}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{where}: {a!r} != {b!r}"


def test_pipeline_outputs_equal_the_golden_ones(tmp_path):
    outs = run(tmp_path)
    assert sorted(outs) == sorted(p.name for p in GOLDEN.iterdir())
    for name, text in outs.items():
        want = (GOLDEN / name).read_text()
        if text == want:
            continue
        if name in MODEL_OUTPUTS:
            diff = _same(json.loads(want), json.loads(text))
            assert diff is None, f"{name} differs from the golden file at {diff}"
            continue
        diff = "".join(
            list(difflib.unified_diff(want.splitlines(True), text.splitlines(True), name, "now"))[:40]
        )
        raise AssertionError(f"{name} differs from the golden file:\n{diff}")


def test_the_float_comparison_is_not_blind():
    base = {"provenance": {"predictions": {"val-s1": {"objects": {"sha256": "a"}}}}, "x": [0.268414, 3]}
    near = {"provenance": {"predictions": {"val-s1": {"objects": {"sha256": "b"}}}}, "x": [0.268415, 3]}
    assert _same(base, near) is None
    assert _same(base, {**near, "x": [0.2685, 3]}) is not None  # a real change of a score
    assert _same(base, {**near, "x": [0.268414, 4]}) is not None  # an integer (a count) exactly
    assert _same({"a": "x", "sha256": "1"}, {"a": "x", "sha256": "2"}) is not None  # other hashes exactly
    assert _same({"a": 1}, {"b": 1}) is not None
