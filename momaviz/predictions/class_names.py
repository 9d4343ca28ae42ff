"""A model's own class list (``--class-names FILE``): which of its class ids is which MOMA class.

A model trained by another tool on the user's own ``data.yaml`` numbers its classes in that file's
order, not the taxonomy's; a COCO-trained model numbers COCO's 80. ``read_class_names`` reads:

- a YOLO ``data.yaml`` (``names`` as a list or as ``{index: name}``): the results' id of a class is
  its index + the ``--category-ids`` base (1 as Ultralytics writes results for a non-COCO dataset,
  0 for YOLOv5's ``segment/val.py``);
- a COCO JSON (a dataset file or a bare list: ``categories`` of ``{id, name}``): the ids as they
  are (Detectron2, MMDetection and YOLACT write the dataset's ids);
- a plain list, one name per line (``classes.txt``; blank lines and ``#`` comments skipped), ids as
  for ``data.yaml``.

Names match the taxonomy after ``taxonomy.normalise_name`` (case, spaces, hyphens). ``ClassTable``
is the result for one category: each id's MOMA class, or 0 where the name is no class of that
category (a COCO model's 77 others: dropped and counted, never scored), and the category's classes
the list lacks (reported "not evaluated", never scored as misses).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..data.taxonomy import CLASSES, Category, find_class
from ..errors import UsageError


@dataclass(frozen=True)
class ModelClasses:
    """A model's classes: ``names[id]`` for every id its results may carry; ``path`` the file."""

    path: Path
    names: dict[int, str]

    def table(self, category: Category) -> ClassTable:
        """Its ids mapped to ``category``'s 1-based taxonomy ids (0: not a class of ``category``)."""
        ids: dict[int, int] = {}
        seen: dict[int, int] = {}
        for i, name in self.names.items():
            found = find_class(name, category)
            ours = found[1] + 1 if found is not None else 0
            if ours and ours in seen:
                raise UsageError(
                    f"{self.path}: class ids {seen[ours]} and {i} both name {CLASSES[category][ours - 1]!r}"
                )
            if ours:
                seen[ours] = i
            ids[i] = ours
        missing = tuple(c for c in range(len(CLASSES[category])) if c + 1 not in seen)
        return ClassTable(str(self.path), ids, dict(self.names), missing)


@dataclass(frozen=True)
class ClassTable:
    """One category's view of a model's classes. ``ids``: the model's id -> the taxonomy's 1-based
    id, 0 for a class that is not one of the category's (dropped); ``missing``: the category's
    0-based classes the model does not have (not evaluated)."""

    source: str
    ids: dict[int, int]
    names: dict[int, str]
    missing: tuple[int, ...]

    def mapping(self, category: Category) -> dict[str, str | None]:
        """``{"model id 'name'": class}`` of the ids that map, for the provenance (the others dropped)."""
        return {f"{i} {self.names[i]!r}": CLASSES[category][t - 1] for i, t in self.ids.items() if t}


def yolo_names(data: object, where: str | Path) -> list[str]:
    """A ``data.yaml``'s ``names`` as Ultralytics reads them (``check_class_names``): a list by
    position, a dict by ``int(key)`` (``0`` and ``'0'`` alike) in numeric order, values as text;
    ``nc``, where given, must be their number. What Ultralytics refuses (no names, a gap, an index
    past the count) and what it would read two ways (two keys of one number, a negative or
    non-integer key) is a ``UsageError`` naming the file."""
    raw = data.get("names") if isinstance(data, dict) else None
    if isinstance(raw, list):
        names = [str(v) for v in raw]
    elif isinstance(raw, dict):
        by_index: dict[int, str] = {}
        for k, v in raw.items():
            try:
                i = int(k)
            except (TypeError, ValueError):
                raise UsageError(f"{where}: 'names' key {k!r} is not a class index (0, 1, ...)") from None
            if isinstance(k, float) or i < 0:
                raise UsageError(f"{where}: 'names' key {k!r} is not a class index (0, 1, ...)")
            if i in by_index:
                raise UsageError(
                    f"{where}: 'names' keys {i} and {k!r} are one index read two ways ({by_index[i]!r} or {v!r})"
                )
            by_index[i] = str(v)
        if by_index and sorted(by_index) != list(range(len(by_index))):
            gaps = sorted(set(range(max(by_index) + 1)) - set(by_index))
            raise UsageError(
                f"{where}: 'names' has indices {sorted(by_index)}: class {gaps[0]} has no name "
                f"(Ultralytics refuses a gap: {len(by_index)} classes need indices 0-{len(by_index) - 1})"
            )
        names = [by_index[i] for i in range(len(by_index))]
    else:
        raise UsageError(f"{where}: no 'names' (a list, or {{index: name}})")
    if not names:
        raise UsageError(f"{where}: 'names' is empty (at least one class is needed)")
    nc = data.get("nc") if isinstance(data, dict) else None
    if nc is not None and nc != len(names):
        raise UsageError(f"{where}: 'nc' is {nc!r} but 'names' has {len(names)} classes")
    return names


def _from_list(path: Path, names: list, base: int) -> dict[int, str]:
    out = {}
    for j, n in enumerate(names):
        if not isinstance(n, str) or not n.strip():
            raise UsageError(f"{path}: class {j} is {n!r}, not a name")
        out[j + base] = n.strip()
    return out


def read_class_names(path: str | Path, base: int = 1) -> ModelClasses:
    """Read a class list (see the module's docstring); ``base``: the results' id of the first class
    of a ``data.yaml`` or a plain list. One-line ``UsageError`` naming the file for anything else."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(
            f"{path}: is a folder; --class-names takes a data.yaml, a COCO JSON or a classes.txt"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"{path}: class names file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"{path}: cannot read the class names ({e.__class__.__name__})") from None
    suffix = path.suffix.lower()
    if suffix == ".json" and base != 1:
        raise UsageError(
            f"{path}: --category-ids {base} cannot apply to a COCO class list (its ids are given); leave it out"
        )
    if suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise UsageError(f"{path}: malformed JSON at line {e.lineno} column {e.colno}: {e.msg}") from None
        cats = data.get("categories") if isinstance(data, dict) else data
        if not isinstance(cats, list) or not cats:
            raise UsageError(f"{path}: no 'categories' list of {{id, name}}")
        names: dict[int, str] = {}
        for j, c in enumerate(cats):
            if not isinstance(c, dict) or type(c.get("id")) is not int or not isinstance(c.get("name"), str):
                raise UsageError(f"{path}: categories[{j}] needs an integer 'id' and a 'name'")
            if c["id"] in names:
                raise UsageError(f"{path}: categories[{j}]: id {c['id']} appears twice")
            names[c["id"]] = c["name"]
        return ModelClasses(path, names)
    if suffix in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise UsageError(f"{path}: not a YAML file ({str(e).splitlines()[0]})") from None
        return ModelClasses(path, _from_list(path, yolo_names(data, path), base))
    lines = [ln.strip() for ln in text.splitlines()]
    names_ = [ln for ln in lines if ln and not ln.startswith("#")]
    if not names_:
        raise UsageError(f"{path}: no class names (one per line)")
    return ModelClasses(path, _from_list(path, names_, base))
