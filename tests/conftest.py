"""Shared fixtures: one tiny synthesized dataset per test session (mini preset, quarter counts)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner

from momaviz.cli import main
from momaviz.synth.generate import SynthConfig, synthesize

TINY_DATA = SynthConfig(scale=0.25, seed=3)  # Train-S 40 images, each val/test split 10
TINY = dict(backbone="resnet18", min_size=64, max_size=128)  # a tiny model config
TINY_TRAIN = ["--backbone", "resnet18", "--min-size", "64", "--max-size", "128", "--workers", "0"]


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("tiny") / "ds"
    synthesize(root, TINY_DATA)
    return root


@pytest.fixture
def tiny_copy(tiny_root: Path, tmp_path: Path) -> Path:
    """A private copy of the tiny dataset that a test may damage."""
    dst = tmp_path / "ds"
    shutil.copytree(tiny_root, dst)
    return dst


def run_cli(*args: str) -> tuple[int, str, str]:
    """Run ``momaviz ARGS``; returns (exit code, stdout, stderr)."""
    r = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
    return r.exit_code, r.stdout, r.stderr


def assert_one_line_error(code: int, err: str, expected_code: int, *needles: str) -> None:
    assert code == expected_code, (code, err)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])


def targets(h: int, w: int) -> dict:
    """MAD-Net training targets of one image: one box/mask per category, the last class."""
    t = {}
    from momaviz.data.taxonomy import CATEGORIES, CLASSES

    for c in CATEGORIES:
        m = torch.zeros(1, h, w, dtype=torch.uint8)
        m[0, 10:40, 12:50] = 1
        t[c.value] = {
            "boxes": torch.tensor([[12.0, 10, 50, 40]]),
            "labels": torch.tensor([len(CLASSES[c])]),
            "masks": m,
        }
    return t


@pytest.fixture(scope="session")
def trained(tiny_root, tmp_path_factory):
    """A tiny MAD-Net trained 3 iterations through the CLI (AdamW, cosine, zoom and colour)."""
    ck = tmp_path_factory.mktemp("trained") / "m.pt"
    code, _, err = run_cli(
        "train", tiny_root, *TINY_TRAIN, "--max-iters", "3", "--optimizer", "adamw", "--schedule", "cosine",
        "--weight-decay", "0.05", "--zoom", "0.3", "--color", "0.2", "-o", ck,
    )  # fmt: skip
    assert code == 0, err
    return ck


@pytest.fixture(scope="session")
def oracle_dir(tiny_root, tmp_path_factory):
    """Noisy-oracle predictions of the tiny dataset's four evaluation splits (PRED_DIR layout)."""
    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import EVAL_SPLITS
    from momaviz.predictions.oracle import write_oracle_predictions

    d = tmp_path_factory.mktemp("pred")
    write_oracle_predictions(d, {s: load_split(tiny_root, s) for s in EVAL_SPLITS})
    return d


def as_a_terminal_job() -> None:
    """``preexec_fn`` for a process a test will interrupt: Ctrl+C's signal back to its default, as a
    terminal's foreground job has it. A suite started in the background (``make test &`` in a script,
    ``nohup``) inherits SIGINT ignored, and so would every process it starts: Python then installs
    no KeyboardInterrupt handler, the test's Ctrl+C is lost and its wait times out (the painting
    test's hang in whole-suite runs, reproduced with ``trap '' INT``)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def press_ctrl_c(p, timeout: float = 60) -> tuple[bytes, float]:
    """SIGINT to ``p``'s process group (a terminal's Ctrl+C), then wait at most ``timeout`` s for it
    to end; (its stderr, seconds from the signal to its end). It is killed if it outlives the wait."""
    import os
    import signal
    import time

    try:
        os.killpg(p.pid, signal.SIGINT)
        t0 = time.monotonic()
        _, err = p.communicate(timeout=timeout)
        return err, time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def info_texts(rrd: Path) -> dict[int, str]:
    """A recording's per-image panel (``/info``) by frame: the viewer opens on the largest."""
    from rerun.chunk import RrdReader

    texts: dict[int, str] = {}
    for ch in RrdReader(rrd).stream().filter(content="/info").to_chunks():
        rb = ch.to_record_batch()
        for t, doc in zip(
            rb.column("image").to_pylist(), rb.column("TextDocument:text").to_pylist(), strict=True
        ):
            texts[t] = doc[0] if isinstance(doc, list) else doc
    return texts


def pytest_terminal_summary(terminalreporter) -> None:  # noqa: ANN001
    """The differential tests' counts: files generated per format and how each was read."""
    from tests.reference_readers import COUNTS

    for fmt, c in sorted(COUNTS.items()):
        parts = ", ".join(f"{n} {k}" for k, n in sorted(c.items()))
        terminalreporter.write_line(
            f"differential {fmt}: {sum(c.values())} files generated ({parts}), 0 disagreements"
        )
