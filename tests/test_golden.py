"""Behaviour unchanged: the whole pipeline's outputs equal the golden ones byte for byte (wall times
and temporary paths masked, recordings by content). See ``tests/golden_pipeline.py``."""

from __future__ import annotations

import difflib

from .golden_pipeline import GOLDEN, run


def test_pipeline_outputs_equal_the_golden_ones(tmp_path):
    outs = run(tmp_path)
    assert sorted(outs) == sorted(p.name for p in GOLDEN.iterdir())
    for name, text in outs.items():
        want = (GOLDEN / name).read_text()
        if text != want:
            diff = "".join(
                list(difflib.unified_diff(want.splitlines(True), text.splitlines(True), name, "now"))[:40]
            )
            raise AssertionError(f"{name} differs from the golden file:\n{diff}")
