"""Where the thesis's printed numbers disagree with themselves, found from the reference data (not
typed in), and the totals block (one joint run vs three per-category runs).

The published rows stay as printed; a footnote next to the row says what does not add up."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..data.taxonomy import CATEGORIES, CLASSES

SLACK = 0.002  # three printed decimals: a mean of rounded values may differ from the rounded mean by this


@dataclass(frozen=True)
class Note:
    table: str
    model: str  # the row's model name as shown
    set: str | None  # the row's set (per-class tables), None for a summary row
    text: str


def _identical(a: dict, b: dict) -> bool:
    return bool(a) and a == b


def thesis_notes(rows: list[Any], per_class_tables: dict, summary_tables: dict, totals: dict) -> list[Note]:
    """Footnotes for the reference rows (``ModelRow`` with ``reference``)."""
    out: list[Note] = []
    ref = [r for r in rows if r.reference]
    for r in ref:
        same = [k for k, t in r.per_class.items() if _identical(t.get("Test-S", {}), t.get("Test-I", {}))]
        for (t, c), num in per_class_tables.items():
            table = r.per_class.get((t, c), {})
            for s, vals in table.items():
                cls = [vals.get(n) for n in CLASSES[c]]
                if vals.get("all") is not None and all(v is not None for v in cls):
                    mean = float(np.mean(cls))
                    if abs(mean - vals["all"]) > SLACK:
                        out.append(Note(num, r.name, s, f"the printed All {vals['all']:.3f} is not the mean of its "
                                        f"classes ({mean:.3f}); kept as printed, it carries into the averages"))  # fmt: skip
            if (t, c) in same and len(same) >= 2:
                out.append(Note(num, r.name, "Test-I", f"identical to Test-S in {len(same)} of the six per-class "
                                "tables: probably a copy, not a second evaluation"))  # fmt: skip
    by_name = {r.name.removesuffix(" (thesis)"): r for r in ref}
    mad, mrc = by_name.get("MAD-Net"), by_name.get("Mask R-CNN")
    if mad is not None and mrc is not None:
        for (t, c), num in per_class_tables.items():
            a = mad.per_class.get((t, c), {}).get("Average mAP", {}).get("all")
            b = mrc.per_class.get((t, c), {}).get("Average mAP", {}).get("all")
            if a is not None and b is not None and a < b:
                out.append(Note(num, mad.name, "Average mAP", f"below Mask R-CNN's {b:.3f}: \"MAD-Net beats Mask R-CNN "
                                "in every category\" does not hold here"))  # fmt: skip
        for c, num in summary_tables.items():
            if c in mad.summary:
                out.append(Note(num, mad.name, None, "the joint run is 12:20:47 in Sec. 4.2.5 and 12:20:48 in Sec. 4.3 "
                                f"(the reference data keeps {totals.get('MAD-Net_training_time_all_categories')})"))  # fmt: skip
    return out


def _secs(hms: str | None) -> float | None:
    if not hms:
        return None
    h, m, s = (int(x) for x in str(hms).replace(" †", "").split(":"))
    return h * 3600 + m * 60 + s


def hms(seconds: float | None) -> str | None:
    """Seconds as ``HH:MM:SS`` (the thesis's training-time format); ``None`` stays ``None``."""
    if seconds is None:
        return None
    s = int(round(seconds))
    return f"{s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def totals_rows(rows: list[Any], totals: dict) -> list[list[str]]:
    """(model, training time of all three categories, GPU memory (largest of its runs), ratio to
    Mask R-CNN's) for the thesis's rows (its totals) and a user's rows covering all three categories."""
    out: list[list[str]] = []
    ref_mrc = _secs(totals.get("Mask R-CNN_training_time_all_categories"))
    gpu_of = {
        r.name: max((v.get("gpu_memory_gb") or 0 for v in r.summary.values()), default=0)
        for r in rows
        if r.reference
    }
    for key, value in totals.items():
        if key.endswith("_training_time_all_categories"):
            name = f"{key.removesuffix('_training_time_all_categories')} (thesis)"
            secs = _secs(value)
            ratio = f"{secs / ref_mrc:.3f}" if secs and ref_mrc else "n/a"
            out.append([name, value, f"{gpu_of[name]:.2f}" if gpu_of.get(name) else "n/a", ratio])
    mine = []
    for r in rows:
        if r.reference or not all(c in r.summary for c in CATEGORIES):
            continue
        per = [_secs(r.summary[c].get("training_time")) for c in CATEGORIES]
        if any(v is None for v in per):
            continue
        secs = per[0] * 3 if r.joint else float(sum(per))  # a joint run's per-category time is a third
        gpus = [r.summary[c].get("gpu_memory_gb") for c in CATEGORIES]
        gpu = max((g for g in gpus if g is not None), default=None)
        mine.append((r.name, secs, gpu, r.joint))
    sep = [m for m in mine if not m[3]]
    for name, secs, gpu, is_joint in mine:
        ratio = f"{secs / sep[0][1]:.3f}" if is_joint and len(sep) == 1 and sep[0][1] else "n/a"
        out.append([name, hms(secs), f"{gpu:.2f}" if gpu is not None else "n/a", ratio])
    return out


TOTALS_HEADER = [
    "Model",
    "Training time, all three categories",
    "GPU memory (GB), largest run",
    "Time ratio to per-category",
]
