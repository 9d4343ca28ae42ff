"""Grasp menus (``SplitAnalysis.grasp_menu``): for each detected object, the (task, grasp type)
pairs its task regions and grasp-type regions offer, and predicted menus scored against the
ground truth's (precision and recall of the pairs, per object)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pycocotools import mask as mask_utils

from ..data.dataset import SplitData
from ..data.geometry import polygons_to_rle
from ..data.taxonomy import CATEGORIES, CLASSES, Category
from ..predictions.detections import Result, rle_for_pycocotools
from ..scoring.protocol import MATCH_IOU, THESIS_SCORE
from .document import Menu, MenuExample, MenuObject, MenuOption, MenuScores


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


def _menu_match(gmenu: list, pmenu: list) -> tuple[list[float], list[float], list[tuple[int, int]]]:
    """Each ground-truth object's best predicted one of its class (mask IoU >= ``MATCH_IOU``, each
    used once): the precision of every predicted menu (0 for unmatched objects), the recall of every
    ground-truth one (0 unmatched), and the (ground truth, prediction) pairs matched."""
    precs: list[float] = []
    recs: list[float] = []
    pairs: list[tuple[int, int]] = []
    used = set()
    for gi, (g, grle) in enumerate(gmenu):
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
            pairs.append((gi, bi))
            pp = _pairs(pmenu[bi][0].menu)
            tp = len(gp & pp)
            precs.append(tp / len(pp) if pp else (1.0 if not gp else 0.0))
            recs.append(tp / len(gp) if gp else 1.0)
        else:
            recs.append(0.0 if gp else 1.0)
    precs.extend(0.0 for k in range(len(pmenu)) if k not in used)
    return precs, recs, pairs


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
    by: dict[Category, dict[int, list]] = {c: {} for c in CATEGORIES}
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
        gt = {c: [(i.class_id, 1.0, polygons_to_rle(i.polygons, rec.height, rec.width)) for i in rec.of(c) if i.polygons]
              for c in CATEGORIES}  # fmt: skip
        gmenu = grasp_menu(
            gt[Category.OBJECTS], gt[Category.GRASP_TYPES], gt[Category.TASK_REGIONS], max_grasps
        )
        pmenu = grasp_menu(*(by[c].get(rec.id, []) for c in CATEGORIES), max_grasps=max_grasps)
        if keep_menus:
            kept[rec.id] = [p for p, _ in pmenu]
        p_, r_, pairs = _menu_match(gmenu, pmenu)
        precs += p_
        recs += r_
        for gi, bi in pairs:
            if len(examples) < 20:
                examples.append(
                    MenuExample(rec.id, gmenu[gi][0].object, pmenu[bi][0].menu, gmenu[gi][0].menu)
                )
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
