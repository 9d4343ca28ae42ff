"""The package's own rules, read from its source: the layers that talk to the user hold their types."""

from __future__ import annotations

from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "momaviz"


def test_no_type_ignore_in_the_pipelines_and_the_cli():
    """Jobs receive the values their fields declare (the CLI converts), so nothing there needs
    silencing; ``make lint`` runs mypy over both packages."""
    found = [
        f"{p.relative_to(PACKAGE.parent)}:{i}"
        for d in ("pipelines", "cli")
        for p in sorted((PACKAGE / d).glob("*.py"))
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if "type: ignore" in line
    ]
    assert not found, found
