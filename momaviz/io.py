"""File helpers: atomic writes and JSON reading with one-line errors."""

from __future__ import annotations

import contextlib
import errno
import gc
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from .errors import MomavizError, OutputError, UsageError

_UMASK = os.umask(0)
os.umask(_UMASK)


_REASONS = {
    errno.ENOSPC: "no space left on device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EACCES: "permission denied",
    errno.EPERM: "permission denied",
    errno.EISDIR: "is a folder",
    errno.ENOTDIR: "a part of its path is a file, not a folder",
    errno.EEXIST: "a part of its path is a file, not a folder",
    errno.EROFS: "read-only file system",
    errno.ENAMETOOLONG: "name too long",
    errno.EIO: "input/output error",
}


def os_reason(e: OSError) -> str:
    """An operating system's failure in words (``no space left on device``, ``permission denied``)."""
    return _REASONS.get(e.errno or 0, (e.strerror or str(e)).lower())


def cannot_write(path: Path, e: OSError | OutputError, what: str = "it") -> OutputError:
    """The one line for an output that could not be written: the path the user asked for and why
    (an ``OutputError`` from inside a temporary folder is named by the folder the user asked for)."""
    reason = e.reason if isinstance(e, OutputError) else os_reason(e)
    return OutputError(f"{path}: cannot write {what}: {reason}", reason)


def _check_output_file(path: Path) -> None:
    if path.is_dir():
        raise OutputError(f"{path}: cannot write it: is a folder (give a file name)", "is a folder")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, what: str = "it") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds.

    An operating-system failure while writing (a full disk, no permission, a folder where the file
    should be) is an ``OutputError`` naming ``path`` and the reason in words; the temporary file is
    removed whatever happens, so a failed write leaves nothing behind."""
    path = Path(path)
    _check_output_file(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:
        raise cannot_write(path, e, what) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the final file the usual mode
        yield tmp_path
        os.replace(tmp_path, path)
    except OSError as e:
        raise cannot_write(path, e, what) from None
    finally:
        with contextlib.suppress(OSError):
            tmp_path.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_dir(out: str | os.PathLike, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``out`` to fill; it replaces ``out`` only if the block
    succeeds (a failed run leaves nothing half-written). ``out`` must not exist or be empty unless
    ``overwrite``."""
    out = Path(out)
    if out.exists() and not overwrite:
        if not out.is_dir():
            raise UsageError(f"{out}: exists and is a file (use --overwrite)")
        if any(out.iterdir()):
            raise UsageError(f"{out}: folder exists and is not empty (use --overwrite)")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    except OSError as e:
        raise cannot_write(out, e) from None
    try:
        os.chmod(tmp, 0o777 & ~_UMASK)
        yield tmp
        if out.is_dir():
            shutil.rmtree(out)
        elif out.exists():
            out.unlink()
        os.replace(tmp, out)
    except (OSError, OutputError) as e:
        raise cannot_write(out, e) from None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def write_files_atomic(files: dict[Path, bytes]) -> None:
    """Write several files all or none: each to a temporary file beside it, then, when every one is
    written, each renamed into place; a failure on the way (``OutputError``) removes the temporary
    files and the ones already renamed, so no partial set is left."""
    tmps: dict[Path, Path] = {}
    placed: list[Path] = []
    made: list[Path] = []  # folders this call created (removed again on failure)
    current = Path()
    try:
        for p, data in files.items():
            current = p
            _check_output_file(p)
            missing = [d for d in (p.parent, *p.parent.parents) if not d.exists()]
            p.parent.mkdir(parents=True, exist_ok=True)
            made += [d for d in reversed(missing) if d not in made]
            fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
            os.close(fd)
            tmps[p] = Path(tmp)
            os.chmod(tmp, 0o666 & ~_UMASK)
            tmps[p].write_bytes(data)
        for p, tmp in tmps.items():
            current = p
            os.replace(tmp, p)
            placed.append(p)
    except BaseException as e:
        for q in placed:
            with contextlib.suppress(OSError):
                q.unlink()
        for tmp in tmps.values():
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
        for d in reversed(made):
            with contextlib.suppress(OSError):
                d.rmdir()
        if isinstance(e, OSError):
            raise cannot_write(current, e) from None
        raise


@contextlib.contextmanager
def all_or_none() -> Iterator[list[Path]]:
    """One command's several outputs: the paths appended to the yielded list (files or folders)
    are removed again if the block fails (a full disk at the second output, Ctrl+C), so a command
    leaves all its outputs or none."""
    written: list[Path] = []
    try:
        yield written
    except BaseException:
        for p in reversed(written):
            with contextlib.suppress(OSError):
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                else:
                    p.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector while allocating many small acyclic objects (a decode of
    100K entries otherwise triggers dozens of full collections); restores the previous state."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def _enc_hook(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} as JSON")


_ENCODER = msgspec.json.Encoder(enc_hook=_enc_hook)


def dumps_json(obj: Any, indent: int | None = None) -> str:
    """Compact JSON (or indented with ``indent``); keys keep insertion order. msgspec encodes ~10x
    faster than the standard library, which matters for 20K-image COCO files."""
    raw = _ENCODER.encode(obj)
    if indent:
        raw = msgspec.json.format(raw, indent=indent)
    return raw.decode()


def write_json_atomic(path: str | os.PathLike, obj: Any, indent: int | None = None) -> None:
    write_bytes_atomic(path, (dumps_json(obj, indent) + "\n").encode())


def read_json(
    path: str | os.PathLike, error: type[MomavizError], what: str = "JSON file", raw: bytes | None = None
) -> Any:
    """Read JSON; a missing or malformed file raises ``error`` naming the file (and line/column).
    ``raw``: the file's bytes, already read (then ``path`` only names it)."""
    path = Path(path)
    if raw is None:
        if not path.is_file():
            raise error(f"{path}: {what} not found")
        raw = path.read_bytes()
    try:
        with gc_paused():
            return msgspec.json.decode(raw)  # 2-3x the standard library's speed on COCO files
    except msgspec.DecodeError:
        pass  # NaN, an integer past 64 bits, or malformed: the standard library decides and explains
    try:
        return json.loads(raw)
    except json.JSONDecodeError as e:
        raise error(f"{path}: malformed JSON at line {e.lineno} column {e.colno}: {e.msg}") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not a UTF-8 text file") from None


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
