"""The size rules, measured: library modules over 500 lines, functions over 60 lines, CLI command
functions over 40 lines (``def`` to its last line, decorators not counted), and the CLI's total.
Prints each breach; exit 1 if any."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "momaviz"
MODULE_MAX, FUNCTION_MAX, COMMAND_MAX, CLI_MAX = 500, 60, 40, 450


def main() -> int:
    bad = 0
    for p in sorted(ROOT.rglob("*.py")):
        n = len(p.read_text().splitlines())
        if n > MODULE_MAX:
            print(f"{p.relative_to(ROOT.parent)}: {n} lines (> {MODULE_MAX})")
            bad += 1
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > FUNCTION_MAX:
                    print(
                        f"{p.relative_to(ROOT.parent)}:{node.lineno} {node.name}: {n} lines (> {FUNCTION_MAX})"
                    )
                    bad += 1
    cli = sorted((ROOT / "cli").glob("*.py"))
    for p in cli:
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.FunctionDef) and any(
                "command" in ast.unparse(d) for d in node.decorator_list
            ):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > COMMAND_MAX:
                    print(
                        f"{p.relative_to(ROOT.parent)}:{node.lineno} {node.name}: {n} lines (> {COMMAND_MAX})"
                    )
                    bad += 1
    total = sum(len(p.read_text().splitlines()) for p in cli)
    print(f"cli: {total} lines in {len(cli)} modules; largest module "
          f"{max(len(p.read_text().splitlines()) for p in ROOT.rglob('*.py'))} lines")  # fmt: skip
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
