"""The package's own rules, read from its source: the layers that talk to the user hold their types."""

from __future__ import annotations

import ast
import re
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


# Third-party packages whose import costs start-up time (measured with ``python -X importtime``:
# torch and torchvision seconds, rerun about 1 s, the others 0.1 to 0.4 s each). A momaviz module
# that imports one of them at its top counts as heavy too.
HEAVY = {"torch", "torchvision", "rerun", "cv2", "hotcoco", "pycocotools", "PIL", "yaml", "tqdm"}


def _module_name(p: Path) -> str:
    parts = list(p.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(p: Path) -> list[tuple[ast.stmt, str, bool]]:
    """(statement, imported module as an absolute name, at the module's top) for every import in
    ``p``, those under ``if TYPE_CHECKING:`` and inside functions included. ``from P import m``
    where ``P.m`` is a module counts as importing ``P.m``."""
    mod = _module_name(p)
    pkg = mod if p.name == "__init__.py" else mod.rsplit(".", 1)[0]
    tree = ast.parse(p.read_text())
    top = {id(n) for n in tree.body} | {
        id(x) for n in tree.body if isinstance(n, ast.If | ast.Try) for x in n.body
    }
    out: list[tuple[ast.stmt, str, bool]] = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            out += [(n, a.name, id(n) in top) for a in n.names]
        elif isinstance(n, ast.ImportFrom):
            base = pkg.split(".")[: len(pkg.split(".")) - n.level + 1] if n.level else []
            name = ".".join(base + ([n.module] if n.module else []))
            subs = [f"{name}.{a.name}" for a in n.names if (PACKAGE.parent / f"{name}.{a.name}".replace(".", "/")).with_suffix(".py").exists() or (PACKAGE.parent / f"{name}.{a.name}".replace(".", "/") / "__init__.py").exists()]  # fmt: skip
            out += [(n, s, id(n) in top) for s in subs] or [(n, name, id(n) in top)]
    return out


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def test_no_import_circle():
    """No module reaches itself through imports: type-only ones and those inside functions count."""
    mods = _modules()
    graph = {m: {t for _, t, _ in _imports(p) if t in mods and t != m} for m, p in mods.items()}
    circles = []
    for start in graph:  # a depth-first search from each module back to itself
        stack, seen = [(start, (start,))], set()
        while stack:
            m, path = stack.pop()
            for t in graph[m]:
                if t == start:
                    circles.append(" -> ".join((*path, t)))
                elif t not in seen:
                    seen.add(t)
                    stack.append((t, (*path, t)))
    assert not circles, circles[:5]


def test_imports_inside_functions_only_keep_a_heavy_import_out_of_start_up():
    """An import sits inside a function only where it keeps a heavy package (``HEAVY``, or a momaviz
    module importing one at its top, directly or not) out of the start-up of the commands that do
    not need it; every other import is at the module's top."""
    mods = _modules()
    top = {m: {t for _, t, at_top in _imports(p) if at_top} for m, p in mods.items()}
    heavy: set[str] = set()

    def is_heavy(t: str) -> bool:  # importing a.b.c runs a and a.b first
        parts = t.split(".")
        return parts[0] in HEAVY or any(".".join(parts[:i]) in heavy for i in range(1, len(parts) + 1))

    grew = True
    while grew:
        new = {m for m, ts in top.items() if any(is_heavy(t) for t in ts)}
        grew, heavy = bool(new - heavy), heavy | new
    bad = [
        f"{p.relative_to(PACKAGE.parent)}:{n.lineno} imports {t}"
        for m, p in mods.items()
        for n, t, at_top in _imports(p)
        if not at_top and not is_heavy(t)
    ]
    assert not bad, bad


def test_the_module_table_of_the_architecture_page_is_the_package():
    """docs/architecture.md's module table lists every module once, and the tests it names exist:
    a newcomer reading it finds the code and the tests that cover it."""
    page = (PACKAGE.parent / "docs" / "architecture.md").read_text()
    table = page[page.index("| module | job | tests |") :].split("\n\n")[0].splitlines()[2:]
    listed = [row.split("|")[1].strip().strip("`") for row in table]
    modules = sorted(
        str(p.relative_to(PACKAGE).with_suffix(""))
        for p in PACKAGE.rglob("*.py")
        if p.name not in ("__init__.py", "__main__.py")
    )
    assert sorted(listed) == modules and len(set(listed)) == len(listed)
    tests = PACKAGE.parent / "tests"
    named = {t for row in table for t in re.findall(r"`((?:\w+/)?test_\w+)`", row.split("|")[3])}
    assert named and not [t for t in named if not (tests / f"{t}.py").is_file()]
    for row in table:  # a module with a test file of its name names it
        mod = row.split("|")[1].strip().strip("`")
        pkg, _, leaf = mod.rpartition("/")
        own = f"{pkg}/test_{leaf}" if pkg else f"test_{leaf}"
        if (tests / f"{own}.py").is_file():
            assert f"`{own}`" in row, mod
