"""Shared fixtures: one tiny synthesized dataset per test session (mini preset, quarter counts)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from momaviz.cli import main
from momaviz.synth.generate import SynthConfig, synthesize

TINY = SynthConfig(scale=0.25, seed=3)  # Train-S 40 images, each val/test split 10


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("tiny") / "ds"
    synthesize(root, TINY)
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
