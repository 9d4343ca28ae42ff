"""File helpers: atomic writes and JSON reading with one-line errors."""

from __future__ import annotations

import contextlib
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

from .errors import MomavizError, UsageError

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the final file the usual mode
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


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
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    os.chmod(tmp, 0o777 & ~_UMASK)
    try:
        yield tmp
        if out.is_dir():
            shutil.rmtree(out)
        elif out.exists():
            out.unlink()
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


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


def read_json(path: str | os.PathLike, error: type[MomavizError], what: str = "JSON file") -> Any:
    """Read JSON; a missing or malformed file raises ``error`` naming the file (and line/column)."""
    path = Path(path)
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
