"""Painting fills in worker processes (``python -m momaviz.record.painters``), in order, for recordings of many images: the same bytes as painting in line."""

from __future__ import annotations

import atexit
import contextlib
import os
import pickle
import queue
import subprocess
import sys
import threading
import weakref
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TypeVar

from .fills import Fill, render_all

K = TypeVar("K")


PARALLEL_MIN = 100  # below this many images, starting the painting processes (about 0.2 s) does not pay


def workers_for(images: int | None) -> int:
    """Painting processes for a recording of ``images`` images: 0 (paint in line) for a short or
    open-ended one, else one per CPU (at most 4)."""
    if images is None or images < PARALLEL_MIN:
        return 0
    return min(os.cpu_count() or 1, 4)


class _Painters:
    """``n`` painting processes (``python -m momaviz.record.painters``), each fed pickled lists of fills on
    its stdin and answering with their PNGs on its stdout, in order; a thread per process drains its
    answers so neither side can block the other on a full pipe. Plain subprocesses rather than
    ``multiprocessing``: no fork of a parent that runs rerun's and torch's threads, and no re-import
    of the caller's main module (a user's unguarded script works)."""

    def __init__(self, n: int) -> None:
        _LIVE.add(self)
        pkg_root = str(Path(__file__).resolve().parent.parent)
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join(filter(None, [pkg_root, os.environ.get("PYTHONPATH")])),
        }
        self.procs = [
            subprocess.Popen(
                [sys.executable, "-m", "momaviz.record.painters"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                env=env,
                start_new_session=True,  # Ctrl+C goes to the parent alone, which closes their input
            )
            for _ in range(n)
        ]
        self.answers: list[queue.SimpleQueue] = [queue.SimpleQueue() for _ in range(n)]
        self.readers = [
            threading.Thread(target=self._drain, args=(p, q), daemon=True)
            for p, q in zip(self.procs, self.answers, strict=True)
        ]
        for t in self.readers:
            t.start()

    @staticmethod
    def _drain(proc: subprocess.Popen, answers: queue.SimpleQueue) -> None:
        try:
            while True:
                answers.put(pickle.load(proc.stdout))  # type: ignore[arg-type]
        except Exception:  # noqa: BLE001  (EOF, a closed pipe after kill: the process ended)
            answers.put(None)

    def send(self, k: int, fs: Sequence[Fill | None]) -> None:
        pickle.dump(list(fs), self.procs[k].stdin, pickle.HIGHEST_PROTOCOL)  # type: ignore[arg-type]
        self.procs[k].stdin.flush()  # type: ignore[union-attr]

    def receive(self, k: int) -> list[bytes | None]:
        answer = self.answers[k].get()
        if answer is None:
            raise RuntimeError(
                f"a fill-painting process ended unexpectedly (exit status {self.procs[k].wait()})"
            )
        ok, value = answer
        if not ok:
            raise RuntimeError(f"fill painting failed: {value}")
        return value

    def close(self) -> None:
        """End of input: each process finishes what it was sent and exits."""
        for p in self.procs:
            with contextlib.suppress(OSError, ValueError):
                p.stdin.close()  # type: ignore[union-attr]
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def kill(self) -> None:
        """Stop now (Ctrl+C, or the consumer failed): kill the processes first, so that closing
        their input cannot block on a full pipe or leave half a job for them to choke on."""
        for p in self.procs:
            with contextlib.suppress(OSError):
                p.kill()
        for p in self.procs:
            p.wait()
            for f in (p.stdin, p.stdout):
                with contextlib.suppress(OSError, ValueError):
                    f.close()  # type: ignore[union-attr]


_LIVE: weakref.WeakSet[_Painters] = weakref.WeakSet()


@atexit.register
def _kill_live() -> None:
    """At exit, painters still running are killed. A Ctrl+C that lands outside ``render_stream``'s
    frame (in the consumer's loop body) leaves the generator, and so its painters, alive until the
    interpreter tears down; there, closing a painter's answer pipe while its reader thread waits on
    it deadlocked the exit (seen under load: the script never ended). Killing them first ends the
    reads, so the exit goes through."""
    for painters in list(_LIVE):
        painters.kill()


def render_stream(
    jobs: Iterable[tuple[K, Sequence[Fill | None]]], workers: int = 0
) -> Iterator[tuple[K, list[bytes | None]]]:
    """Each job's key with the PNGs of its fills, in the order given. With ``workers`` > 0 the fills
    are painted in that many processes (``_Painters``), a few images ahead of the consumer (which
    logs the previous ones meanwhile); the bytes are the same either way. Consumes ``jobs`` lazily."""
    if workers <= 0:
        for key, fs in jobs:
            yield key, render_all(fs)
        return
    painters = _Painters(workers)
    ahead: deque[tuple[K, int]] = deque()
    try:
        for i, (key, fs) in enumerate(jobs):
            painters.send(i % workers, fs)
            ahead.append((key, i % workers))
            if len(ahead) > 4 * workers:
                k, w = ahead.popleft()
                yield k, painters.receive(w)
        while ahead:
            k, w = ahead.popleft()
            yield k, painters.receive(w)
    except BaseException:  # Ctrl+C (wherever it landed: a half-sent job too), an error, or the
        painters.kill()  # consumer stopped early (GeneratorExit): the painters' work is not wanted
        raise
    painters.close()


def _serve() -> None:
    """A painting process: read pickled lists of fills from stdin until it ends, answer each with
    (True, their PNGs) or (False, what went wrong) on stdout."""
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    try:
        while True:
            try:
                fs = pickle.load(inp)
            except (EOFError, pickle.UnpicklingError):
                return  # end of input, or half a job: the parent was interrupted mid-send
            try:
                answer: tuple[bool, object] = (True, render_all(fs))
            except Exception as e:  # noqa: BLE001  (reported to the parent, which raises)
                answer = (False, f"{type(e).__name__}: {e}")
            pickle.dump(answer, out, pickle.HIGHEST_PROTOCOL)
            out.flush()
    except (KeyboardInterrupt, BrokenPipeError):
        return  # Ctrl+C reaches the whole process group, or the parent went: the parent reports it


if __name__ == "__main__":
    _serve()
