"""Terminal plumbing for ``cli``: error mapping, progress bars, option parsing helpers."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Any, overload

import click

from ..data.taxonomy import CATEGORIES, Category, Split, parse_category, parse_split
from ..errors import MomavizError

PathType = click.Path(path_type=Path)


@functools.cache
def command_error(code: int) -> type[click.ClickException]:
    """The exception click ends a command with, one line on stderr, for exit ``code``: click reads
    ``exit_code`` from the class (a class constant), so one class per code."""
    return type(f"CommandError{code}", (click.ClickException,), {"exit_code": code})


def handle_errors(fn: Callable) -> Callable:
    """Turn a ``MomavizError`` into one line on stderr and its exit code (no traceback)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except MomavizError as e:
            raise command_error(e.exit_code)(str(e)) from None
        except KeyboardInterrupt:
            raise command_error(130)("interrupted") from None

    return wrapper


def choice(values: type[Enum] | tuple[str | Enum, ...]) -> click.Choice:
    return click.Choice([getattr(v, "value", v) for v in values])


@overload
def parse_splits(values: tuple[str, ...], default: tuple[Split, ...]) -> tuple[Split, ...]: ...
@overload
def parse_splits(values: tuple[str, ...], default: None) -> tuple[Split, ...] | None: ...
def parse_splits(values: tuple[str, ...], default: tuple[Split, ...] | None) -> tuple[Split, ...] | None:
    """Repeated and comma-separated split names, either spelling, in the order given; ``default``
    when none is given."""
    out: list[Split] = []
    for v in values:
        for part in v.split(","):
            if part.strip() and (s := parse_split(part)) not in out:
                out.append(s)
    return tuple(out) if out else default


@overload
def parse_categories(
    values: tuple[str, ...], default: tuple[Category, ...] = CATEGORIES
) -> tuple[Category, ...]: ...
@overload
def parse_categories(values: tuple[str, ...], default: None) -> tuple[Category, ...] | None: ...
def parse_categories(
    values: tuple[str, ...], default: tuple[Category, ...] | None = CATEGORIES
) -> tuple[Category, ...] | None:
    """Category names as given; ``default`` when none is given."""
    return tuple(parse_category(c) for c in values) or default


class Bars:
    """The library's ``Stage``: one tqdm bar per stage on stderr, the previous one closed."""

    def __init__(self, announce: bool = False) -> None:
        self.bar: Any = None
        self.announce = announce  # also name each stage on stderr (the demo's long stages)

    def __call__(self, name: str, total: int) -> Any:
        from tqdm import tqdm

        self.close()
        if self.announce:
            click.echo(f"- {name}", err=True)
        self.bar = tqdm(
            total=total or None, desc=name, file=sys.stderr, disable=None, dynamic_ncols=True, leave=False
        )
        return self.bar

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> Bars:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def option_rows(rows: list[tuple[str, Any, Any, str | None]]) -> Callable:
    def deco(f: Callable) -> Callable:
        for flag, kind, default, help in reversed(rows):
            t = click.Choice(kind) if isinstance(kind, tuple) else kind
            f = click.option(flag, type=t, default=default, show_default=default is not None, help=help)(f)
        return f

    return deco


class DefaultGroup(click.Group):
    """A group whose first argument, where it names none of its commands, goes to the ``default``
    one: ``momaviz audit ROOT ...`` is ``momaviz audit run ROOT ...``, and ``momaviz audit apply ...``
    the other command."""

    def __init__(self, *args: Any, default: str, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.default = default

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h"):
            args = [self.default, *args]
        return super().parse_args(ctx, args)
