"""Faults a user's machine has: a full disk at the first write and at a later one, a folder where an
output file should be, an input of the wrong kind, a real full tmpfs; Ctrl+C during a command.

Every writing command is run with its writes failing (``OSError(ENOSPC)``: the data written, the
rename into place, or rerun's file writer stopping). Each must end with one line naming what it
could not write and why in words, a non-zero exit, and nothing in its output folder.
"""

from __future__ import annotations

import errno
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import TINY_TRAIN, as_a_terminal_job, assert_one_line_error, press_ctrl_c, run_cli

SCENES = Path(__file__).parent / "fixtures" / "labelme-scenes"


def _commands(root: Path, oracle: Path, ck: Path, out: Path) -> dict[str, list]:
    """Every command that writes, with its outputs under ``out``."""
    imgs = root / "val-s1" / "images"
    return {
        "synth": ["synth", out / "ds", "--preset", "mini", "--scale", "0.05", "--workers", "1"],
        "foregrounds": ["foregrounds", out / "fg", "--resolution", "0.1"],
        "export": ["export", "yolo", root, out / "y", "--category", "objects", "--split", "val-s1"],
        "import-coco": ["import", "coco", out / "i", "--split", "val-s1", root / "val-s1/annotations/objects.json", imgs],
        "import-labelme": ["import", "labelme", out / "l", SCENES, "--split", "test-i", "--other-classes", "drop"],
        "train": ["train", root, *TINY_TRAIN, "--max-iters", "1", "-o", out / "m.pt"],
        "predict": ["predict", root, "--checkpoint", ck, "--split", "val-s1", "-o", out / "pred"],
        "eval": ["eval", root, "--predictions", oracle, "--split", "val-s1", "-o", out / "r.json",
                 "--rrd", out / "e.rrd", "--rrd-limit", "2"],
        "compare": ["compare", root, "--predictions", oracle, "--predictions", oracle, "--name", "a", "--name", "b",
                    "--split", "val-s1", "--limit", "2", "-o", out / "c.rrd"],
        "view": ["view", root, "--split", "val-s1", "--limit", "2", "-o", out / "v.rrd"],
        "curves": ["curves", ck, "-o", out / "k.rrd"],
        "detect": ["detect", imgs / "000001.jpg", "--checkpoint", ck, "-o", out / "d.rrd"],
        "analyze": ["analyze", root, "--predictions", oracle, "--split", "val-s1", "-o", out / "a.json",
                    "--rrd", out / "a.rrd", "--rrd-limit", "2"],
        "check": ["check", root, "--split", "val-s1", "--json", out / "f.json"],
        "audit": ["audit", root, "--predictions", oracle, "--split", "val-s1", "-o", out / "au.json",
                  "--md", out / "au.md"],
        "plant": ["plant", root, out / "p", "--rate", "0.1", "--split", "val-s1"],
    }  # fmt: skip


class Fault:
    """Arms one kind of write to fail with ENOSPC at its ``n``-th call (counted from 1)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, kind: str, n: int) -> None:
        self.calls, self.n = 0, n

        def hit() -> bool:
            self.calls += 1
            return self.calls == self.n

        def enospc() -> OSError:
            return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        if kind == "write":  # the data: every file momaviz writes goes through one of these
            for name in ("write_bytes", "write_text"):
                orig = getattr(Path, name)

                def patched(self_: Path, data: object, *a: object, _orig=orig, **k: object) -> int:
                    if hit():
                        raise enospc()
                    return _orig(self_, data, *a, **k)

                monkeypatch.setattr(Path, name, patched)
        elif kind == "rename":  # the rename into place (torch.save and rerun write to the temporary file)
            orig_replace = os.replace

            def replace(a: object, b: object, *args: object, **kw: object) -> None:
                if hit():
                    raise enospc()
                orig_replace(a, b, *args, **kw)

            monkeypatch.setattr(os, "replace", replace)
        else:  # rerun's file writer stops (what a full disk does to a recording)
            import rerun as rr

            orig_flush = rr.RecordingStream.flush

            def flush(self_: object, *a: object, **k: object) -> None:
                if hit():
                    raise RuntimeError("File-writer thread shut down prematurely")
                orig_flush(self_, *a, **k)

            monkeypatch.setattr(rr.RecordingStream, "flush", flush)


WRITES_A_RECORDING = {"eval", "compare", "view", "curves", "detect", "analyze"}


@pytest.mark.parametrize(
    "kind,n", [("write", 1), ("write", 2), ("rename", 1), ("rename", 2), ("recording", 1)]
)
@pytest.mark.parametrize(
    "command", ["synth", "foregrounds", "export", "import-coco", "import-labelme", "train", "predict", "eval",
                "compare", "view", "curves", "detect", "analyze", "check", "audit", "plant"],
)  # fmt: skip
def test_a_failing_write_is_one_line_and_leaves_nothing(
    command, kind, n, tiny_root, oracle_dir, trained, tmp_path, monkeypatch
):
    if kind == "recording" and command not in WRITES_A_RECORDING:
        pytest.skip("writes no recording")
    out = tmp_path / "out"
    out.mkdir()
    args = _commands(tiny_root, oracle_dir, trained, out)[command]
    fault = Fault(monkeypatch, kind, n)
    code, _, err = run_cli(*args)
    monkeypatch.undo()
    if fault.calls < n:  # it writes fewer times than that: it must have succeeded, whole
        assert code == 0, err
        return
    reason = "the file writer stopped" if kind == "recording" else "no space left on device"
    assert_one_line_error(code, err, 1, "cannot write", reason)
    assert str(tmp_path) in err and ".tmp" not in err and ".partial-" not in err  # the path asked for
    left = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    if command == "train" and left == ["m.pt"]:  # its last complete epoch stays, and it says so
        assert "m.pt holds the last complete checkpoint (epoch 0, iteration 1)" in err
        return
    assert not left, left


def test_an_output_that_is_a_folder(tiny_root, oracle_dir, tmp_path):
    folder = tmp_path / "r.json"
    folder.mkdir()
    code, _, err = run_cli("eval", tiny_root, "--predictions", oracle_dir, "--split", "val-s1", "-o", folder)
    assert_one_line_error(code, err, 1, str(folder), "is a folder")
    code, _, err = run_cli("view", tiny_root, "--split", "val-s1", "--limit", "1", "-o", folder)
    assert_one_line_error(code, err, 1, str(folder), "is a folder")
    assert list(tmp_path.iterdir()) == [folder] and not list(folder.iterdir())


def test_a_part_of_the_output_path_is_a_file(tiny_root, oracle_dir, tmp_path):
    (tmp_path / "f").write_text("x")
    code, _, err = run_cli("eval", tiny_root, "--predictions", oracle_dir, "--split", "val-s1",
                           "-o", tmp_path / "f" / "r.json")  # fmt: skip
    assert_one_line_error(code, err, 1, "cannot write", "is a file, not a folder")


def test_inputs_of_the_wrong_kind(tiny_root, oracle_dir, tmp_path):
    pred = tmp_path / "pred"
    shutil.copytree(oracle_dir, pred)
    f = pred / "val-s1" / "objects.json"
    f.unlink()
    f.mkdir()  # a folder where a category's results file should be: never "not evaluated"
    code, _, err = run_cli(
        "eval", tiny_root, "--predictions", pred, "--split", "val-s1", "-o", tmp_path / "r.json"
    )
    assert_one_line_error(code, err, 1, "objects.json", "is a folder")
    code, _, err = run_cli("eval", tiny_root, "--predictions", oracle_dir / "val-s1" / "objects.json",
                           "--split", "val-s1", "-o", tmp_path / "r.json")  # fmt: skip
    assert_one_line_error(code, err, 1, "objects.json", "is not a folder")
    assert not (tmp_path / "r.json").exists()


def _tmpfs(path: Path, size: str) -> bool:
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True,
                       timeout=30)  # fmt: skip
    return r.returncode == 0


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("mount"), reason="mounting a tmpfs needs root")
def test_a_real_full_disk(tiny_root, oracle_dir, tmp_path):
    full = tmp_path / "full"
    if not _tmpfs(full, "64k"):
        pytest.skip("this machine does not allow mounting a tmpfs")
    try:
        code, _, err = run_cli("eval", tiny_root, "--predictions", oracle_dir, "--split", "val-s1",
                               "-o", full / "r.json")  # fmt: skip
        assert_one_line_error(code, err, 1, str(full / "r.json"), "no space left on device")
        code, _, err = run_cli("view", tiny_root, "--split", "val-s1", "--limit", "5", "-o", full / "v.rrd")
        assert_one_line_error(code, err, 1, str(full / "v.rrd"), "no space left on device")
        assert not list(full.iterdir())
    finally:
        subprocess.run(["umount", str(full)], capture_output=True, timeout=30)


# ------------------------------------------------------------------------------------------- Ctrl+C


def _interrupted(args: list, ready, cwd: Path, wait: float = 0.3) -> tuple[int, str, float]:
    """Run ``momaviz ARGS`` as a terminal's foreground job, press Ctrl+C once ``ready()`` (the work
    has visibly begun: a temporary output grows) and ``wait`` s more; (exit status, stderr, seconds
    from Ctrl+C to its end). Every wait is bounded."""
    p = subprocess.Popen(
        [sys.executable, "-m", "momaviz", *map(str, args)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        cwd=cwd, start_new_session=True, preexec_fn=as_a_terminal_job,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 180
        while not ready():
            assert p.poll() is None, f"it ended first: {p.stderr.read().decode()[-800:]}"
            assert time.monotonic() < deadline, "its work never began"
            time.sleep(0.05)
        time.sleep(wait)
    except BaseException:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        raise
    err, took = press_ctrl_c(p)
    return p.returncode, err.decode(errors="replace"), took


def _last_line(err: str) -> str:
    return [ln for ln in err.replace("\r", "\n").splitlines() if ln.strip()][-1]


def _grown(folder: Path, pattern: str, size: int = 1) -> bool:
    return any(f.is_file() and f.stat().st_size >= size for f in folder.glob(pattern))


def test_ctrl_c_while_synthesizing_with_workers(tmp_path):
    code, err, took = _interrupted(["synth", tmp_path / "ds", "--preset", "mini", "--scale", "4", "--workers", "2"],
                                   lambda: _grown(tmp_path, ".ds.partial-*/train-s/images/*.jpg"), tmp_path)  # fmt: skip
    assert code == 130 and _last_line(err) == "Error: interrupted", err[-800:]
    assert "Traceback" not in err and "SpawnPoolWorker" not in err
    assert took < 10, took
    assert not list(tmp_path.iterdir())  # no partial dataset, no temporary folder


def test_ctrl_c_while_recording_with_painting_processes(tmp_path):
    from momaviz.record.painters import PARALLEL_MIN

    ds = tmp_path / "ds"
    code, _, err = run_cli("synth", ds, "--preset", "mini", "--scale", "0.8", "--seed", "2")
    assert code == 0, err
    out = tmp_path / "o"
    out.mkdir()
    n = len(list((ds / "train-s" / "images").iterdir()))
    assert n >= PARALLEL_MIN  # enough images for the painting processes to start
    code, err, took = _interrupted(["view", ds, "--split", "train-s", "--limit", str(n), "-o", out / "v.rrd"],
                                   lambda: _grown(out, ".v.rrd.*.tmp", 20000), tmp_path)  # fmt: skip
    assert code == 130 and _last_line(err) == "Error: interrupted", err[-800:]
    assert "Traceback" not in err
    assert took < 10, took
    assert not list(out.iterdir())
    stray = subprocess.run(["pgrep", "-f", "momaviz.record.painters"], capture_output=True, timeout=30).stdout
    assert not stray.strip(), stray  # no painting process outlives the command


def test_ctrl_c_during_training_keeps_the_last_epoch(tiny_root, tmp_path):
    ck = tmp_path / "m.pt"
    code, err, took = _interrupted(["train", tiny_root, *TINY_TRAIN, "--epochs", "200", "-o", ck], ck.is_file,
                                   tmp_path, wait=0.5)  # fmt: skip
    assert code == 130, err[-800:]
    assert "Traceback" not in err and took < 10
    last = _last_line(err)
    assert "holds the last complete checkpoint (epoch " in last and "--resume" in last and str(ck) in last, (
        last
    )
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    code, _, err = run_cli("train", tiny_root, *TINY_TRAIN, "--epochs", "1", "--resume", "-o", ck)
    assert code == 0, err  # the kept checkpoint goes on
