"""Recordings and where they go: the fixed recording id, the atomic save to a file, and the stream
into a running Rerun viewer (``Destination``)."""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from ..errors import OutputError, UsageError
from ..io import atomic_path
from .destination import (
    DEFAULT_VIEWER,
    VIEWER_PROGRAM_ENV,
    Destination,
    address,
    no_viewer,
    reachable,
)
from .frames import Frames
from .style import APP_ID

# Chunks are flushed by size only (never by the 200 ms clock): each chunk costs about 1.2 KiB of
# schema, and a slow producer otherwise writes one per entity every 200 ms (measured: 274 chunks
# and 0.35 MiB of schemas in an 80-image evaluation recording).
BATCHER = rr.ChunkBatcherConfig(flush_tick=24 * 3600.0, flush_num_bytes=32 << 20)


def new_recording(kind: str, key: str) -> rr.RecordingStream:
    """A recording with a fixed id derived from ``key`` and no wall-clock or tick timelines."""
    rid = hashlib.sha256(f"{kind}:{key}".encode()).hexdigest()[:32]
    rec = rr.RecordingStream(APP_ID, recording_id=rid, send_properties=False, batcher_config=BATCHER)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


PANELS = (
    rrb.BlueprintPanel(state="collapsed"),
    rrb.SelectionPanel(state="collapsed"),
    rrb.TimePanel(state="collapsed"),
)


def _spawn_viewer(rec: rr.RecordingStream) -> str:
    """Start a Rerun viewer (``VIEWER_PROGRAM_ENV``, else ``rerun`` beside this Python or on the
    PATH) on the default port, unless one listens there already; returns its URL."""
    if reachable(DEFAULT_VIEWER):
        return DEFAULT_VIEWER
    exe = os.environ.get(VIEWER_PROGRAM_ENV) or shutil.which("rerun", path=str(Path(sys.executable).parent))
    exe = exe or shutil.which("rerun")
    if not exe:
        raise OutputError("--spawn: no Rerun viewer program found (rerun-sdk installs one as `rerun`)")
    port = address(DEFAULT_VIEWER)[1]
    try:
        rr.spawn(port=port, connect=False, executable_path=exe, hide_welcome_screen=True, recording=rec)
    except Exception as e:  # noqa: BLE001  (rerun's own errors from starting a process)
        raise OutputError(f"--spawn: could not start the viewer {exe}: {e}") from None
    deadline = time.monotonic() + SPAWN_WAIT
    while time.monotonic() < deadline:
        if reachable(DEFAULT_VIEWER, 0.5):
            return DEFAULT_VIEWER
        time.sleep(0.2)
    raise OutputError(
        f"--spawn: started {exe}, but no viewer listens on port {port} after {SPAWN_WAIT:.0f} s "
        "(a machine without a display cannot show the native viewer: write a file with -o instead)"
    )


SPAWN_WAIT = 30.0  # s a started viewer has to listen


class _Viewer:
    """The viewer a recording streams into: asked, after each batch of rows, whether it is still
    there. Gone, a stream-only recording stops at once (``OutputError``); one that also writes a
    file goes on to write it whole, and says so at the end. ``seen``: the images sent before the
    last time it was there."""

    def __init__(self, url: str, file: Path | None) -> None:
        self.url, self.file = url, file
        self.rows, self.seen, self.gone = 0, 0, False

    def check(self, rows: int) -> None:
        self.rows += rows
        if not self.gone:
            self.still_there()
        if self.gone and self.file is None:
            raise OutputError(self.message())

    def still_there(self) -> bool:
        if reachable(self.url):
            self.seen = self.rows
        else:
            self.gone = True
        return not self.gone

    def message(self) -> str:
        kept = f"; {self.file} is whole (open it with: rerun {self.file})" if self.file is not None else ""
        return f"the viewer at {self.url} went away after {self.seen} images{kept}"


def _open_tab(bp: rrb.Blueprint, tab: str) -> None:
    """Make ``tab`` (``outer/inner`` for a tab in a tab) the one the viewer opens on."""
    tabs = bp.root_container
    for part in tab.split("/"):
        names = [str(getattr(v, "name", "")) for v in getattr(tabs, "contents", [])]
        if part not in names:
            raise UsageError(
                f"--open-tab {tab!r}: no tab {part!r} here; its tabs are {', '.join(map(repr, names))}"
            )
        tabs.active_tab = names.index(part)  # type: ignore[union-attr]
        tabs = tabs.contents[names.index(part)]  # type: ignore[union-attr]


def save(
    dest: Destination | Path,
    rec: rr.RecordingStream,
    bp: rrb.Blueprint,
    fill: Callable[[rr.RecordingStream, Frames], None],
    tab: str | None = None,
) -> None:
    """Send the recording to ``dest``: ``fill`` logs the static entities to the stream and the
    per-image rows to the ``Frames`` (sent as they fill up, and the rest at the end). A file is
    written to a temporary file and renamed into place when complete; a viewer gets the blueprint
    first, then the rows as they are sent. ``tab``: the name of the tab the viewer opens on (default:
    the first; ``outer/inner`` for a tab in a tab)."""
    dest = Destination.of(dest)
    if tab is not None:
        _open_tab(bp, tab)
    viewer = None
    if dest.streams:
        url = _spawn_viewer(rec) if dest.spawn else dest.connect
        assert url is not None
        if not reachable(url):
            raise OutputError(no_viewer(url))
        viewer = _Viewer(url, dest.path)
    if dest.path is None:
        assert viewer is not None
        _stream(rec, bp, fill, viewer)
        return
    with atomic_path(dest.path, "the recording") as tmp:
        try:
            if viewer is None:
                rec.save(str(tmp), default_blueprint=bp)
            else:
                rec.set_sinks(rr.GrpcSink(viewer.url), rr.FileSink(str(tmp)))
                rec.send_blueprint(bp)
            frames = Frames(rec, viewer.check if viewer is not None else None)
            fill(rec, frames)
            frames.flush()
            _flush(rec, tmp, viewer is not None)
            rec.disconnect()
        except RuntimeError as e:  # Rust's file writer stopped; it does not say why: ask the disk
            _keep_dead(rec)
            raise _writer_failed(dest.path, tmp, e) from None
        except BaseException:
            if viewer is not None:  # a viewer's sink may hang its stream's end
                _keep_dead(rec)
            raise
    if viewer is not None and (viewer.gone or not viewer.still_there()):
        raise OutputError(viewer.message())


def _stream(
    rec: rr.RecordingStream,
    bp: rrb.Blueprint,
    fill: Callable[[rr.RecordingStream, Frames], None],
    viewer: _Viewer,
) -> None:
    """A recording sent to a viewer only: rows go as they are sent; the end waits (bounded) until
    the viewer has them all."""
    rec.set_sinks(rr.GrpcSink(viewer.url))
    rec.send_blueprint(bp)
    frames = Frames(rec, viewer.check)
    try:
        fill(rec, frames)
        frames.flush()
    except BaseException:  # the viewer went (OutputError), Ctrl+C, a bad input: its sink may hang
        _keep_dead(rec)
        raise
    try:
        rec.flush(timeout_sec=STREAM_FLUSH)
        rec.disconnect()
    except Exception:  # noqa: BLE001  (rerun's own: the viewer stopped taking rows)
        _keep_dead(rec)
        viewer.gone = True
        raise OutputError(viewer.message()) from None
    if not viewer.still_there():
        raise OutputError(viewer.message())


STREAM_FLUSH = 60.0  # s a viewer has to take the last rows


_DEAD: list[rr.RecordingStream] = []


def _keep_dead(rec: rr.RecordingStream) -> None:
    """A stream whose file writer or viewer died stays referenced for the process's life: dropped,
    rerun's sweep of orphaned streams (run from any later stream's ``__del__``, at any garbage
    collection) waits on the dead sink for ever (seen: a test process stuck in
    ``RecordingStream.__del__`` inside numpy, minutes after a full-disk test). A module's list is
    not enough: the interpreter's shutdown clears module globals, and the stream's ``__del__`` then
    hung the process at exit (seen: the whole suite passed, then never ended); so one reference is
    leaked outright (the process's end frees the memory). Its at-exit flush would wait too:
    unregistered."""

    rr.unregister_shutdown()
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(rec))
    _DEAD.append(rec)


FLUSH_STEP = 1.0  # s: rerun's flush is asked this long at a time
FLUSH_STALL = 60.0  # s of flushing without the file growing: its writer is gone


def _disk_full(tmp: Path) -> bool:
    try:
        return shutil.disk_usage(tmp.parent).free < (1 << 20)
    except OSError:
        return False


def _flush(rec: rr.RecordingStream, tmp: Path, streams: bool = False) -> None:
    """``rec.flush()`` with a bound. Once rerun's file writer has died (a full disk) its flush can
    wait for ever (seen in a test process, racing with the writer's end); so it is asked a second
    at a time, and a full disk, or a minute without the file growing, ends it (``RuntimeError``).
    With a viewer beside the file (``streams``), a viewer that has gone away is not the file's
    fault: its sink's error ends the flush, and the file is checked afterwards."""

    last, since = -1, time.monotonic()
    while True:
        try:
            rec.flush(timeout_sec=FLUSH_STEP)
            return
        except Exception as e:  # noqa: BLE001  (a timeout, or the writer stopped: rerun's own errors)
            if streams and "gRPC" in str(e):
                return  # the viewer's sink; the file sink has flushed (``save`` says the viewer went)
            if "shut down" in str(e) or _disk_full(tmp):
                raise RuntimeError(str(e)) from None
            size = tmp.stat().st_size if tmp.exists() else -1
            if size != last:
                last, since = size, time.monotonic()
            elif time.monotonic() - since > FLUSH_STALL:
                raise RuntimeError("its file writer stopped writing") from None


def _writer_failed(path: Path, tmp: Path, e: RuntimeError) -> OutputError:
    """The one line for a recording whose file writer stopped (a full disk, as a rule)."""
    reason = "no space left on device" if _disk_full(tmp) else f"the file writer stopped ({e})"
    return OutputError(f"{path}: cannot write the recording: {reason}")
