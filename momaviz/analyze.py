"""Why a model fails, and what it would offer a prosthesis: error breakdown, twins, confusion, grasp menu.

All functions return data (the typed ``analysis_doc`` structs); the report and the recording display them.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from pycocotools import mask as mask_utils

from .analysis_doc import (
    AnalysisDoc,
    CategoryAnalysis,
    ClassNamesInfo,
    Confusion,
    ErrorBreakdown,
    Menu,
    MenuExample,
    MenuObject,
    MenuOption,
    MenuScores,
    PairsFound,
    Rate,
    SplitAnalysis,
    Twins,
    TwinsAt,
)
from .dataset import ImageRecord, SplitData, load_split
from .detections import Result, rle_for_pycocotools
from .engine import Protocol, gt_dict, prepare_dets
from .geometry import polygons_to_rle
from .matching import match_image, match_one
from .predictions import Predictions
from .protocol import ANALYSIS_THRESHOLDS, MATCH_IOU, THESIS_SCORE
from .slices import slice_section
from .taxonomy import CATEGORIES, CLASSES, Category, Split
from .twins import TWIN_IOU, twin_pairs

THRESHOLDS = ANALYSIS_THRESHOLDS
ERROR_TYPES = ("Cls", "Loc", "Both", "Dupe", "Bkg", "Miss")


def _hotcoco_eval(gt: dict | Path, dets: list, c: Category, iou_type: str, drop: Sequence[int] = ()):  # noqa: ANN202
    """The engine on one file (its COCO dict, ``SplitData.coco``, or its path); ``drop``: 0-based
    classes left out (the model's class list lacks them)."""
    import hotcoco
    import msgspec

    gt = gt_dict(gt, c)
    if drop:
        gt = {**gt, "annotations": [a for a in gt["annotations"] if a["category_id"] - 1 not in drop]}
    coco_gt = hotcoco.COCO(gt)
    coco_dt = coco_gt.loadRes(msgspec.to_builtins(dets)) if dets else coco_gt.loadRes([])
    ev = hotcoco.COCOeval(coco_gt, coco_dt, iou_type)
    ev.params.iouThrs = [MATCH_IOU]
    return coco_gt, coco_dt, ev


def error_breakdown(
    gt: dict | Path,
    entries: Sequence[Result],
    c: Category,
    iou_type: str = "segm",
    score_threshold: float = THESIS_SCORE,
    drop: Sequence[int] = (),
) -> ErrorBreakdown:
    """TIDE error types at IoU 0.5 (background below IoU 0.1): count of each and the AP each costs;
    ``drop``: 0-based classes whose ground truth is left out (not evaluated)."""
    dets = [d for d in prepare_dets(entries, iou_type, Protocol.THESIS) if d.score >= score_threshold]
    _, _, ev = _hotcoco_eval(gt, dets, c, iou_type, drop)
    with contextlib.redirect_stdout(io.StringIO()):
        ev.evaluate()
        t = ev.tide_errors(pos_thr=MATCH_IOU, bg_thr=0.1)
    return ErrorBreakdown(
        t["ap_base"],
        {k: int(t["counts"].get(k, 0)) for k in ERROR_TYPES},
        {k: float(t["delta_ap"].get(k, 0.0)) for k in (*ERROR_TYPES, "FP", "FN")},
    )


def coco_ignored(data: SplitData, dets: Sequence[Result], c: Category) -> set[int]:
    """Indices of ``dets`` that COCO's evaluation ignores (``matching.match_image``, box IoU): on a
    crowd region of their class, or past the 100 best of their class on their image."""
    by_img: dict[int, list[int]] = {}
    for i, d in enumerate(dets):
        by_img.setdefault(int(d.image_id), []).append(i)
    recs = data.by_id()
    out: set[int] = set()
    for iid, idx in by_img.items():
        if iid not in recs:
            continue
        m = match_one(recs[iid], c, [dets[i] for i in idx])
        _, ign, _ = m.outcome("bbox")
        out.update(i for i, flag in zip(idx, ign, strict=True) if flag)
    return out


def confusion(
    gt: dict | Path,
    entries: Sequence[Result],
    c: Category,
    score_threshold: float = THESIS_SCORE,
    drop: Sequence[int] = (),
    data: SplitData | None = None,
) -> Confusion:
    """Rows = ground-truth class (+ background), columns = predicted class (+ background), IoU 0.5
    (``drop``: classes whose ground truth is left out). With ``data`` the detections COCO ignores
    (``coco_ignored``: on a crowd region, past the 100 best) are left out, as ``eval`` leaves them
    out of TP and FP; the engine's matrix would count them as background false positives."""
    kept = [e for e in entries if e.score >= score_threshold]
    if data is not None:
        ign = coco_ignored(data, kept, c)
        kept = [e for i, e in enumerate(kept) if i not in ign]
    dets = prepare_dets(kept, "bbox", Protocol.THESIS)
    _, _, ev = _hotcoco_eval(gt, dets, c, "bbox", drop)
    cm = ev.confusion_matrix(iou_thr=MATCH_IOU)
    names = [*CLASSES[c], "background"]
    return Confusion(names, np.asarray(cm["matrix"]).astype(int).tolist())


# -------------------------------------------------------------------------------------------- twins


def _gt_rles(rec: ImageRecord, c: Category) -> list[dict]:
    return [polygons_to_rle(i.polygons, rec.height, rec.width) for i in rec.of(c)]


def twin_recall(
    data: SplitData,
    entries: Sequence[Result],
    c: Category,
    thresholds: Sequence[float] = THRESHOLDS,
    iou: float = TWIN_IOU,
    drop: Sequence[int] = (),
) -> Twins:
    """Recall (mask IoU >= 0.5, same class) on twin instances vs the rest, per class and threshold,
    and per twin pair how many members are found; instances of ``drop`` (0-based classes the model
    lacks) are not counted."""
    names = CLASSES[c]
    by_img: dict[int, list[Result]] = {}
    for e in entries:
        by_img.setdefault(int(e.image_id), []).append(e)
    out = Twins(list(thresholds), 0, {})
    acc = {
        t: {
            "twin": np.zeros((len(names), 2), int),
            "rest": np.zeros((len(names), 2), int),
            "pairs": [0, 0, 0],
        }
        for t in thresholds
    }
    for rec in data.images:
        inst = rec.of(c)
        if not inst:
            continue
        twins = twin_pairs(rec, c, iou)
        out.pairs += len(twins)
        in_twin = {i for p in twins for i in p}
        rles = _gt_rles(rec, c)
        gl = np.array([i.class_id + 1 for i in inst])
        crowd = np.array([int(i.iscrowd) for i in inst])
        dets = by_img.get(rec.id, [])
        for t in thresholds:
            ds = [d for d in dets if d.score >= t and d.segmentation is not None]
            matched = match_image(
                np.zeros((len(inst), 4)),
                gl,
                crowd,
                np.zeros((len(ds), 4)),
                np.array([d.category_id for d in ds]),
                np.array([d.score for d in ds]),
                gt_rles=rles,
                det_rles=[d.segmentation for d in ds],
            ).gt_matched
            a = acc[t]
            for k, g in enumerate(inst):
                if g.class_id in drop:
                    continue
                key = "twin" if k in in_twin else "rest"
                a[key][g.class_id, 0] += 1
                a[key][g.class_id, 1] += int(matched[k])
            for i, j in twins:
                a["pairs"][int(matched[i]) + int(matched[j])] += 1
    for t, a in acc.items():

        def rate(arr: np.ndarray) -> Rate:
            per = {n: (float(arr[k, 1] / arr[k, 0]) if arr[k, 0] else None) for k, n in enumerate(names)}
            tot = arr.sum(0)
            return Rate(per, float(tot[1] / tot[0]) if tot[0] else None, int(tot[0]))

        out.per_threshold[str(t)] = TwinsAt(rate(a["twin"]), rate(a["rest"]), PairsFound(*a["pairs"]))
    out.verdict = twin_verdict(out)
    return out


def twin_verdict(tw: Twins) -> str:
    """Which explanation the numbers support, from the twin pairs with at least one member found:
    if both members are found much more often at a low score threshold than at the thesis's 0.5, the
    second detection exists with a split score (a softmax head shares one proposal's probability
    between the two classes); if not, it is never produced (e.g. dropped by NMS)."""
    if tw.pairs == 0:
        return "no twin instances in these ground truths"
    hi_t, lo_t = max(tw.thresholds), min(tw.thresholds)
    hi, lo = tw.per_threshold[str(hi_t)].pairs_found, tw.per_threshold[str(lo_t)].pairs_found

    def both_share(f: PairsFound) -> float | None:
        found = f.one + f.both
        return f.both / found if found else None

    sh, sl = both_share(hi), both_share(lo)
    if sh is None:
        return f"no twin pair has a member found at score >= {hi_t}"
    if sh >= 0.8:
        return f"of the twin pairs found at score >= {hi_t}, {sh:.0%} have both members: no twin problem"
    if sl is not None and sl >= sh + 0.2:
        return (
            f"both twins are found in {sh:.0%} of the found pairs at score >= {hi_t} but {sl:.0%} at >= {lo_t}: "
            "the second twin is there with a split score, as a softmax head gives (one proposal cannot score "
            "two classes >= 0.5)"
        )
    lo_txt = "n/a" if sl is None else f"{sl:.0%}"
    if sh >= 0.5:
        return (
            f"both twins are found in most found pairs ({sh:.0%} at score >= {hi_t}, {lo_txt} at >= {lo_t}): "
            "a mild twin deficit"
        )
    return (
        f"both twins are found in {sh:.0%} of the found pairs at score >= {hi_t} and {lo_txt} at >= {lo_t}: the "
        "second twin is not produced even at low scores, which points at the detection being suppressed (NMS) "
        "rather than at softmax score splitting"
    )


# --------------------------------------------------------------------------------------- grasp menu


def _on(inner: dict, outer: dict, share: float = 0.5) -> bool:
    """At least ``share`` of ``inner``'s mask lies inside ``outer``."""
    a = float(mask_utils.area(inner))
    if a == 0:
        return False
    inter = float(mask_utils.area(mask_utils.merge([inner, outer], intersect=True)))
    return inter / a >= share


def grasp_menu(
    objects: list[tuple[int, float, dict]],
    grasps: list[tuple[int, float, dict]],
    tasks: list[tuple[int, float, dict]],
    max_grasps: int = 8,
) -> list[tuple[MenuObject, dict]]:
    """Per object (class id, score, RLE): for each task on it, the grasp types on it that lie in that
    task region, ranked by score (grasp score x task score); at most ``max_grasps`` distinct grasp
    types per object (a commercial hand holds up to eight). Each with its RLE (its box is the RLE's)."""
    out = []
    for oc, os_, orle in objects:
        g_on = [(g, s, r) for g, s, r in grasps if _on(r, orle)]
        t_on = [(t, s, r) for t, s, r in tasks if _on(r, orle)]
        menu: dict[str, list[tuple[str, float]]] = {}
        for t, ts, tr in t_on:
            for g, gs, gr in g_on:
                if _on(gr, tr):
                    menu.setdefault(CLASSES[Category.TASK_REGIONS][t], []).append(
                        (CLASSES[Category.GRASP_TYPES][g], gs * ts)
                    )
        allowed: list[str] = []
        for opts in sorted(menu.values(), key=lambda v: -max(s for _, s in v)):
            for g, _ in sorted(opts, key=lambda x: -x[1]):
                if g not in allowed and len(allowed) < max_grasps:
                    allowed.append(g)
        final = {}
        for task, opts in sorted(menu.items()):
            best: dict[str, float] = {}
            for g, s in opts:
                if g in allowed:
                    best[g] = max(best.get(g, 0.0), s)
            final[task] = [MenuOption(g, round(s, 4)) for g, s in sorted(best.items(), key=lambda x: -x[1])]
        box = [float(v) for v in mask_utils.toBbox(orle)]
        out.append((MenuObject(CLASSES[Category.OBJECTS][oc], round(os_, 4), final, box), orle))
    return out


def _pairs(menu: Menu) -> set[tuple[str, str]]:
    return {(t, o.grasp) for t, opts in menu.items() for o in opts}


def menu_scores(
    data: SplitData,
    preds: dict[Category, list[Result]],
    max_grasps: int = 8,
    score_threshold: float = THESIS_SCORE,
    keep_menus: int = 0,
    first: Sequence[int] = (),
) -> MenuScores:
    """Predicted menus against ground-truth menus: per object matched by class and mask IoU >= 0.5,
    precision and recall of its (task, grasp type) pairs; unmatched objects count as 0. The menus of
    ``keep_menus`` images are kept: those of ``first`` (image ids) first, then in file order."""
    by = {c: {} for c in CATEGORIES}
    for c in CATEGORIES:
        for e in preds.get(c, []):
            if e.score >= score_threshold and e.segmentation is not None:
                by[c].setdefault(int(e.image_id), []).append(
                    (e.category_id - 1, e.score, rle_for_pycocotools(e.segmentation))
                )
    precs: list[float] = []
    recs: list[float] = []
    examples: list[MenuExample] = []
    kept: dict[int, list[MenuObject]] = {}
    for rec in data.images:
        gt = {
            c: [
                (i.class_id, 1.0, polygons_to_rle(i.polygons, rec.height, rec.width))
                for i in rec.of(c)
                if i.polygons
            ]
            for c in CATEGORIES
        }
        gmenu = grasp_menu(
            gt[Category.OBJECTS], gt[Category.GRASP_TYPES], gt[Category.TASK_REGIONS], max_grasps
        )
        pmenu = grasp_menu(*(by[c].get(rec.id, []) for c in CATEGORIES), max_grasps=max_grasps)
        if keep_menus:
            kept[rec.id] = [p for p, _ in pmenu]
        used = set()
        for g, grle in gmenu:
            best, bi = 0.0, None
            for k, (p, prle) in enumerate(pmenu):
                if k in used or p.object != g.object:
                    continue
                iou = float(np.asarray(mask_utils.iou([prle], [grle], [0]))[0, 0])
                if iou > best:
                    best, bi = iou, k
            gp = _pairs(g.menu)
            if bi is not None and best >= MATCH_IOU:
                used.add(bi)
                pp = _pairs(pmenu[bi][0].menu)
                tp = len(gp & pp)
                precs.append(tp / len(pp) if pp else (1.0 if not gp else 0.0))
                recs.append(tp / len(gp) if gp else 1.0)
                if len(examples) < 20:
                    examples.append(MenuExample(rec.id, g.object, pmenu[bi][0].menu, g.menu))
            else:
                recs.append(0.0 if gp else 1.0)
        precs.extend(0.0 for k in range(len(pmenu)) if k not in used)
    return MenuScores(
        len(recs),
        float(np.mean(precs)) if precs else None,
        float(np.mean(recs)) if recs else None,
        max_grasps,
        examples,
        _first(kept, first, keep_menus) if keep_menus else None,  # image id -> its objects and menus
    )


def _first(menus: dict[int, list[MenuObject]], first: Sequence[int], n: int) -> dict[int, list[MenuObject]]:
    """``n`` of ``menus``: the images of ``first`` (in its order) first, then the rest in file order."""
    order = [i for i in first if i in menus] + [i for i in menus if i not in set(first)]
    return {i: menus[i] for i in order[:n]}


# ------------------------------------------------------------------------------------------ driver


def analyze(
    root: str | Path,
    preds: Predictions,
    splits: Sequence[Split],
    max_grasps: int = 8,
    progress: Callable[[str], object] | None = None,
    keep_menus: int = 0,
    name: str | None = None,
    datas: Mapping[Split, SplitData] | None = None,
    bootstrap: int = 0,
    seed: int = 0,
    first: Mapping[Split, Sequence[int]] | None = None,
) -> AnalysisDoc:
    """The whole analysis document for one model's predictions (``keep_menus``: also keep the
    predicted menus of that many images per split, for a recording; ``name``: the model's; ``datas``:
    the splits already loaded, else read here; ``bootstrap``, ``seed``: intervals of AP by slice;
    ``first``: per split the images whose menus are kept first)."""
    root = Path(root)
    doc = AnalysisDoc(TWIN_IOU, {}, model=name)
    for s in splits:
        data = datas[s] if datas is not None and s in datas else load_split(root, s)
        sb = SplitAnalysis()
        objects_gt: dict | None = None  # each file decoded once, from the bytes loaded with the records
        for c in CATEGORIES:
            entries = preds.get(s, c)
            if entries is None:
                continue
            if progress:
                progress(f"{s.display} {c.value}")
            if objects_gt is None:  # every category's slices need it
                objects_gt = data.coco(Category.OBJECTS)
            gt = objects_gt if c is Category.OBJECTS else data.coco(c)
            drop = preds.not_evaluated_classes(c)
            setattr(sb, c.value, CategoryAnalysis(
                {t: error_breakdown(gt, entries, c, t, drop=drop) for t in ("bbox", "segm")},
                confusion(gt, entries, c, drop=drop, data=data),
                twin_recall(data, entries, c, drop=drop) if c is not Category.OBJECTS else None,
                slice_section(gt, objects_gt, entries, c, data, bootstrap, seed, drop),
            ))  # fmt: skip
        if all((s, c) in preds for c in CATEGORIES):
            evaluated = data.without_classes(preds.not_evaluated())
            sb.grasp_menu = menu_scores(
                evaluated, {c: preds.get(s, c) or [] for c in CATEGORIES}, max_grasps, keep_menus=keep_menus,
                first=(first or {}).get(s, ()),
            )  # fmt: skip
        doc.splits[s.value] = sb
    if preds.class_names is not None:  # the model's own class list: what was left out
        doc.class_names = ClassNamesInfo(
            str(preds.class_names.path),
            {
                c.value: [CLASSES[c][i] for i in t.missing]
                for c, t in preds.tables.items()
                if t.missing and any((s, c) in preds for s in splits)
            },
            {f"{s.value}/{c.value}": d for (s, c), d in preds.dropped.items()},
        )
    return doc
