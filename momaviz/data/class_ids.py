"""Class names decide over ids: how one COCO file's ``categories`` give its ids to the taxonomy's
classes (``ClassIds``), or why the file is refused (a name that is no class, a list that reads two
ways). ``dataset.with_taxonomy_ids`` applies it to a file's annotations; ``validate`` reports it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import taxonomy
from .taxonomy import CLASSES, Category


@dataclass(frozen=True)
class ClassIds:
    """How one COCO file's ``categories`` give its ids to the taxonomy's classes: by name.

    ``remap`` is ``None`` when the file's ids are the taxonomy's (every name at the taxonomy's id for
    it, after ``taxonomy.normalise_name``, or a list without names): the ids are used as they are.
    Otherwise ``remap`` maps each listed id to the taxonomy's 1-based id of its name, and an id the
    list does not hold is unknown. ``problems``: one sentence per entry whose name is not a class of
    the category (or names a class twice); ``ambiguous``: one per entry that makes the list read
    two ways (an id listed twice with two names, an entry without a name among named ones): such a
    file is refused."""

    remap: tuple[tuple[int, int], ...] | None = None
    problems: tuple[str, ...] = ()
    ambiguous: tuple[str, ...] = ()

    @property
    def refusals(self) -> tuple[str, ...]:
        """Every reason the file is refused (ambiguities first)."""
        return self.ambiguous + self.problems

    def lookup(self, ids: np.ndarray) -> np.ndarray:
        """(N,) int64: the taxonomy's 1-based id of each of the file's ``ids``; 0 where unknown."""
        ids = np.asarray(ids, np.int64)
        if self.remap is None:
            return ids
        src, dst = (np.array(v, np.int64) for v in zip(*sorted(self.remap), strict=True))
        at = np.clip(np.searchsorted(src, ids), 0, src.size - 1)
        return np.where(src[at] == ids, dst[at], 0)

    def describe(self, category: Category) -> str:
        """``id 1 'cup' -> cup (2), id 2 'bottle' -> bottle (1)``: the ids that move."""
        if self.remap is None:
            return ""
        return ", ".join(f"id {a} -> {CLASSES[category][b - 1]} ({b})" for a, b in self.remap if a != b)


def class_ids_of(categories: Sequence[tuple[int, str | None]], category: Category) -> ClassIds:
    """The ``ClassIds`` of a file of ``category`` whose ``categories`` list is (id, name) pairs."""
    k = len(CLASSES[category])
    ambiguous: list[str] = []
    first: dict[int, tuple[int, str | None]] = {}
    for j, (i, name) in enumerate(categories):
        if i in first and first[i][1] != name:
            ambiguous.append(
                f"categories[{j}]: id {i} is listed twice, as {first[i][1]!r} (categories[{first[i][0]}]) "
                f"and as {name!r}: which class its annotations are is not said"
            )
        first.setdefault(i, (j, name))
    named = [isinstance(n, str) for _, n in categories]
    if any(named) and not all(named):
        j = named.index(False)
        ambiguous.append(
            f"categories[{j}]: id {categories[j][0]} has no name while the others are named: its "
            "annotations could be read by the taxonomy's id or the list's names (name every class, or none)"
        )
    if ambiguous:
        return ClassIds(None, (), tuple(ambiguous))
    if not categories or not any(named):
        return ClassIds()  # no names to decide: the ids are the taxonomy's, as they always were
    pairs: list[tuple[int, int]] = []
    problems: list[str] = []
    seen: dict[int, int] = {}
    for j, (i, name) in enumerate(categories):
        found = taxonomy.find_class(name, category)  # type: ignore[arg-type]
        at = f" (the taxonomy's id {i} is {CLASSES[category][i - 1]})" if 1 <= i <= k else ""
        if found is None:
            other = taxonomy.find_class(name)  # type: ignore[arg-type]
            what = f"a {other[0].value} class, " if other is not None else ""
            problems.append(
                f"categories[{j}]: id {i} is named {name!r}, {what}not among the {category.value} classes "
                f"({', '.join(CLASSES[category])}){at}"
            )
            continue
        ours = found[1] + 1
        if ours in seen:
            problems.append(
                f"categories[{j}]: id {i} is named {name!r}, the class id {seen[ours]} already names"
            )
            continue
        seen[ours] = i
        pairs.append((int(i), ours))
    if problems or all(a == b for a, b in pairs):
        return ClassIds(None, tuple(problems))
    return ClassIds(tuple(pairs), ())


def coco_class_ids(data: dict, category: Category) -> ClassIds:
    """``class_ids_of`` a COCO dict's ``categories`` (entries without an integer id are skipped)."""
    cats = [
        (c["id"], c.get("name"))
        for c in data.get("categories", ())
        if isinstance(c, dict) and isinstance(c.get("id"), int)
    ]
    return class_ids_of(cats, category)
