"""Where a recording goes: a file, a running Rerun viewer, or both (``Destination``); what the
command line says of them. No rerun import here: the CLI builds these before any recording."""

from __future__ import annotations

import socket
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

from ..errors import OutputError, UsageError

DEFAULT_VIEWER = "rerun+http://127.0.0.1:9876/proxy"  # where a Rerun viewer listens by default
VIEWER_PROGRAM_ENV = "MOMAVIZ_VIEWER"  # the program --spawn starts (default: rerun, beside Python)
CONNECT_TIMEOUT = 2.0  # s: a viewer that does not take a connection in this time is not there


def viewer_url(value: str) -> str:
    """A ``--connect`` value as a viewer's gRPC URL: a port (``9877``), ``host:port``, or a URL
    (``rerun+http://host:port/proxy``, as the viewer prints it)."""
    v = value.strip()
    if v.isdigit():
        return f"rerun+http://127.0.0.1:{v}/proxy"
    if "://" not in v:
        return f"rerun+http://{v}/proxy"
    return v


def address(url: str) -> tuple[str, int]:
    parts = urlsplit(url.removeprefix("rerun+"))
    try:
        port = parts.port
    except ValueError:
        port = None
    if not parts.hostname:
        raise UsageError(f"--connect {url!r}: not a viewer address (rerun+http://HOST:PORT/proxy, or a port)")
    return parts.hostname, port or 9876


def reachable(url: str, timeout: float = CONNECT_TIMEOUT) -> bool:
    try:
        with socket.create_connection(address(url), timeout=timeout):
            return True
    except OSError:
        return False


@dataclass(frozen=True)
class Destination:
    """Where a recording goes: ``path``, a file (written to a temporary file and renamed into place
    when whole); ``connect``, the gRPC URL of a running Rerun viewer to stream into; ``spawn``: start a
    viewer and stream into it. A file and a viewer can go together (both get every row)."""

    path: Path | None = None
    connect: str | None = None
    spawn: bool = False

    def __post_init__(self) -> None:
        if self.connect is not None and self.spawn:
            raise UsageError("--connect and --spawn: give one of them")
        if self.path is None and self.connect is None and not self.spawn:
            raise UsageError("a recording needs somewhere to go: a file (-o FILE), --connect or --spawn")

    @classmethod
    def of(cls, d: Destination | Path | str) -> Destination:
        return d if isinstance(d, Destination) else cls(Path(d))

    @property
    def files(self) -> list[Path]:
        """The file it writes, if any: what a failed command removes with its other outputs."""
        return [self.path] if self.path is not None else []

    @property
    def streams(self) -> bool:
        return self.connect is not None or self.spawn

    def check_viewer(self) -> None:
        """Raise ``OutputError`` now, before any work, when ``connect`` names a viewer that is not there."""
        if self.connect is not None and not reachable(self.connect):
            raise OutputError(no_viewer(self.connect))

    def __str__(self) -> str:
        where = [str(self.path)] if self.path is not None else []
        if self.connect is not None:
            where.append(f"the viewer at {self.connect}")
        elif self.spawn:
            where.append("a new viewer")
        return " and ".join(where)


def no_viewer(url: str) -> str:
    """The one line for a viewer that is not there."""
    return f"no Rerun viewer at {url} (connection refused): start one with `rerun`, or give --spawn"
