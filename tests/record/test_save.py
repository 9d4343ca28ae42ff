"""record/save.py and destination.py: a recording streamed into a running viewer (a ``rerun --save``
server stands in for it: it writes what it receives), with or without a file, and the viewer that
is not there or goes away."""

from __future__ import annotations

import os
import re
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from momaviz.errors import OutputError, UsageError
from momaviz.record.destination import Destination, viewer_url
from momaviz.record.frames import FRAME_BATCH, Frames
from momaviz.record.save import new_recording, save

from ..conftest import assert_one_line_error, run_cli

RERUN = str(Path(sys.executable).with_name("rerun"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


@pytest.fixture
def viewer(tmp_path: Path):
    """A stand-in viewer on a free port: ``rerun --save`` writes the stream it gets to a file."""
    port = free_port()
    out = tmp_path / "received.rrd"
    env = {**os.environ, "RUST_LOG": "off"}
    p = subprocess.Popen([RERUN, "--save", str(out), "--port", str(port)], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 60
    while not listening(port):
        assert p.poll() is None and time.monotonic() < deadline, "the stand-in viewer did not start"
        time.sleep(0.1)
    yield p, f"rerun+http://127.0.0.1:{port}/proxy", out
    stop(p)


def stop(p: subprocess.Popen) -> None:
    """End the stand-in viewer: its process group (the ``rerun`` script runs the viewer as a child)."""
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGTERM)
        p.wait(timeout=30)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # the child writes its file and goes
        if subprocess.run(["pgrep", "-g", str(p.pid)], capture_output=True, timeout=30).returncode:
            return
        time.sleep(0.1)


def points_fill(n: int, midway=None):
    """A ``fill`` that logs ``n`` frames of points (``midway`` called after the first batch)."""

    def fill(rec: rr.RecordingStream, frames: Frames) -> None:
        rec.log("legend", rr.TextDocument("static"), static=True)
        for i in range(n):
            rec.set_time("image", sequence=i)
            rec.log("pts", rr.Points2D(np.full((3, 2), i, np.float32)))
            frames.next_frame()
            if midway is not None and i == FRAME_BATCH - 1:
                midway()

    return fill


def entities(path: Path) -> set[str]:
    return {str(c.entity_path) for c in RrdReader(path).stream().to_chunks()}


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(rrb.Spatial2DView(name="points", origin="/"))


def test_viewer_url_takes_a_port_an_address_or_a_url() -> None:
    assert viewer_url("9877") == "rerun+http://127.0.0.1:9877/proxy"
    assert viewer_url("host:9000") == "rerun+http://host:9000/proxy"
    assert viewer_url("rerun+http://10.0.0.2:9876/proxy") == "rerun+http://10.0.0.2:9876/proxy"


def test_a_destination_needs_somewhere_to_go() -> None:
    with pytest.raises(UsageError, match="-o FILE"):
        Destination()
    with pytest.raises(UsageError, match="one of them"):
        Destination(connect=viewer_url("9877"), spawn=True)


@pytest.mark.timeout(180)
def test_stream_and_file_get_the_same_rows_and_the_blueprint(viewer, tmp_path: Path) -> None:
    p, url, received = viewer
    out = tmp_path / "rec.rrd"
    save(Destination(out, url), new_recording("t", "k"), blueprint(), points_fill(5))
    save(Destination(connect=url), new_recording("t", "k2"), blueprint(), points_fill(5))
    stop(p)  # it writes what it got
    assert {"/pts", "/legend"} <= entities(out)
    assert {"/pts", "/legend"} <= entities(received)
    assert RrdReader(out).blueprints() and RrdReader(received).blueprints()
    n_pts = [c.num_rows for c in RrdReader(out).stream().filter(content="/pts").to_chunks()]
    assert sum(n_pts) == 5


@pytest.mark.timeout(120)
def test_no_viewer_is_one_line_naming_the_address_not_a_hang(tmp_path: Path) -> None:
    url = viewer_url(str(free_port()))
    t0 = time.monotonic()
    with pytest.raises(OutputError, match=re.escape(f"no Rerun viewer at {url}")):
        Destination(tmp_path / "x.rrd", url).check_viewer()
    with pytest.raises(OutputError, match=re.escape(f"no Rerun viewer at {url}")):
        save(Destination(tmp_path / "x.rrd", url), new_recording("t", "k"), blueprint(), points_fill(2))
    assert time.monotonic() - t0 < 20
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.timeout(180)
def test_a_viewer_gone_mid_stream_ends_the_stream_with_one_line(viewer) -> None:
    p, url, _ = viewer
    with pytest.raises(
        OutputError, match=re.escape(f"the viewer at {url} went away after {FRAME_BATCH} images") + "$"
    ):
        save(Destination(connect=url), new_recording("t", "k"), blueprint(),
             points_fill(3 * FRAME_BATCH, midway=lambda: stop(p)))  # fmt: skip


@pytest.mark.timeout(180)
def test_a_viewer_gone_mid_stream_leaves_the_file_whole(viewer, tmp_path: Path) -> None:
    p, url, _ = viewer
    out = tmp_path / "rec.rrd"
    with pytest.raises(OutputError, match=f"went away after {FRAME_BATCH} images; {out} is whole"):
        save(Destination(out, url), new_recording("t", "k"), blueprint(),
             points_fill(2 * FRAME_BATCH + 5, midway=lambda: stop(p)))  # fmt: skip
    n_pts = [c.num_rows for c in RrdReader(out).stream().filter(content="/pts").to_chunks()]
    assert sum(n_pts) == 2 * FRAME_BATCH + 5


@pytest.mark.timeout(240)
def test_spawn_starts_the_viewer_program_and_streams_into_it(tmp_path: Path, monkeypatch) -> None:
    """--spawn starts ``MOMAVIZ_VIEWER`` (here a script that runs a saving ``rerun`` on the port it
    is given) when no viewer listens on the default port."""
    import momaviz.record.save as save_mod

    port = free_port()
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    monkeypatch.setattr(save_mod, "DEFAULT_VIEWER", url)
    received = tmp_path / "spawned.rrd"
    script = tmp_path / "viewer.sh"
    script.write_text(
        '#!/bin/sh\nfor a in "$@"; do case $a in --port=*) port=${a#--port=};; esac; done\n'
        f"RUST_LOG=off exec {RERUN} --save {received} --port $port >/dev/null 2>&1\n"
    )
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("MOMAVIZ_VIEWER", str(script))
    try:
        save(Destination(spawn=True), new_recording("t", "k"), blueprint(), points_fill(4))
    finally:
        subprocess.run(["pkill", "-f", "--", f"--port {port}"], timeout=30)  # "--": the pattern is no option
    deadline = time.monotonic() + 30
    while not received.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1)
    assert "/pts" in entities(received)


@pytest.mark.timeout(240)
def test_view_streams_into_a_running_viewer_with_and_without_a_file(
    viewer, tiny_root, tmp_path: Path
) -> None:
    p, url, received = viewer
    port = url.rsplit(":", 1)[1].split("/")[0]
    code, out, err = run_cli("view", tiny_root, "--connect", port, "-o", tmp_path / "v.rrd")
    assert code == 0, err
    assert f"streamed to the viewer at {url}" in out and "written to" in out
    code, out, err = run_cli("view", tiny_root, "--connect", port)
    assert code == 0, err
    stop(p)
    assert "/image" in entities(tmp_path / "v.rrd") and "/image" in entities(received)


@pytest.mark.timeout(120)
def test_recording_commands_say_where_it_goes_in_one_line(tiny_root, tmp_path: Path) -> None:
    code, _, err = run_cli("view", tiny_root)
    assert_one_line_error(code, err, 2, "(-o FILE), --connect or --spawn")
    port = str(free_port())
    for args in (["view", tiny_root], ["curves", tmp_path / "none.json"]):
        code, _, err = run_cli(*args, "--connect", port, "-o", tmp_path / "x.rrd")
        assert_one_line_error(code, err, 1, f"no Rerun viewer at rerun+http://127.0.0.1:{port}/proxy")
    code, _, err = run_cli("eval", tiny_root, "--predictions", tmp_path, "--connect", port)
    assert_one_line_error(code, err, 1, "no Rerun viewer at")
    assert not list(tmp_path.iterdir())
