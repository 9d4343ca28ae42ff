"""Bootstrap intervals over images for AP at IoU 0.5: how much of a difference between two models is
noise of the image sample. Resampling images with replacement is done with weights (an image drawn
w times counts its detections and ground truth w times), which gives COCO's 101-point AP of the
resampled set exactly, the set being the drawn images with each image's copies side by side in
image order (what pycocotools sees in a file written so): the copies of a detection are adjacent
in score order, and the interpolated precision only looks at the end of such a run. The one
exception is a run of equal scores on one image with true and false positives mixed (quantised
scores make them common): there the copies interleave (a1 a2 a1' a2', not a1 a1' a2 a2'), so such
a run is spelled out copy by copy (``_tied_runs``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

LEVEL = 0.95


@dataclass(frozen=True, eq=False)
class Records:
    """The engine's per-detection outcome at IoU 0.5 (at most max-dets per image and class, crowd
    matches ignored), for one split x category x IoU type. ``image`` (D,) index into the images,
    ``cls`` (D,) 0-based class, ``score`` (D,), ``tp`` (D,) bool; ``n_gt`` (I, K) non-ignored
    ground truth per image and class."""

    image: np.ndarray
    cls: np.ndarray
    score: np.ndarray
    tp: np.ndarray
    n_gt: np.ndarray


def records_from_evalimgs(
    evalimgs: Sequence, image_ids: Sequence[int], k: int, n_thr: int, t50: int
) -> Records:
    """``Records`` from a COCO engine's ``evalImgs`` (pycocotools' or hotcoco's per image x class
    entries, area range "all" only)."""
    index = {int(i): j for j, i in enumerate(image_ids)}
    img, cls, score, tp = [], [], [], []
    n_gt = np.zeros((len(image_ids), k), np.int64)
    for e in evalimgs:
        if not e:
            continue
        j, c = index[int(e["image_id"])], int(e["category_id"]) - 1
        ign = np.asarray(e["dtIgnore"], dtype=bool).reshape(n_thr, -1)[t50]
        matched = np.asarray(e["dtMatches"], dtype=np.float64).reshape(n_thr, -1)[t50] > 0
        keep = ~ign
        s = np.asarray(e["dtScores"], dtype=np.float64)[keep]
        img.append(np.full(len(s), j))
        cls.append(np.full(len(s), c))
        score.append(s)
        tp.append(matched[keep])
        n_gt[j, c] += int((~np.asarray(e["gtIgnore"], dtype=bool)).sum())
    cat = lambda xs, t: np.concatenate(xs).astype(t) if xs else np.zeros(0, t)  # noqa: E731
    return Records(cat(img, np.int64), cat(cls, np.int64), cat(score, np.float64), cat(tp, bool), n_gt)


def _tied_runs(image: np.ndarray, score: np.ndarray, tp: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) in score order of the runs of two or more detections of one image with one
    score and both outcomes: the ones whose copies interleave."""
    if len(score) < 2:
        return []
    new = np.r_[True, (image[1:] != image[:-1]) | (score[1:] != score[:-1])]
    starts = np.flatnonzero(new)
    stops = np.r_[starts[1:], len(score)]
    return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True)
            if b - a > 1 and tp[a:b].any() and not tp[a:b].all()]  # fmt: skip


def _ap(tps: np.ndarray, fps: np.ndarray, npos: float, recall_thresholds: np.ndarray) -> float:
    """COCO's interpolated AP of one cumulative TP / FP sequence."""
    recall = tps / npos
    with np.errstate(invalid="ignore", divide="ignore"):
        prec = np.nan_to_num(tps / (tps + fps))
    prec = np.maximum.accumulate(prec[::-1])[::-1]  # the envelope: max precision to the right
    idx = np.searchsorted(recall, recall_thresholds, side="left")
    q = np.where(idx < len(prec), prec[np.minimum(idx, len(prec) - 1)], 0.0)
    return float(q.mean())


def ap_of_weights(rec: Records, weights: np.ndarray, recall_thresholds: np.ndarray) -> np.ndarray:
    """(B, K) AP at IoU 0.5 of ``B`` weighted image sets (``weights`` (B, I): how often each image
    is drawn); NaN where a class has no ground truth in the set."""
    b, k = weights.shape[0], rec.n_gt.shape[1]
    out = np.full((b, k), np.nan)
    npos = weights @ rec.n_gt  # (B, K)
    for c in range(k):
        sel = np.flatnonzero(rec.cls == c)
        order = sel[np.argsort(-rec.score[sel], kind="mergesort")]
        w = weights[:, rec.image[order]]  # (B, D)
        t = rec.tp[order]
        runs = _tied_runs(rec.image[order], rec.score[order], t)
        if not runs:
            tps = np.cumsum(w * t, axis=1)
            fps = np.cumsum(w * ~t, axis=1)
        for r in range(b):
            if npos[r, c] == 0:
                continue
            if len(order) == 0:
                out[r, c] = 0.0
                continue
            if runs:  # the tied runs copy by copy, everything else weighted
                idx, wt = _spelled_out(w[r], runs)
                tt = t[idx]
                out[r, c] = _ap(np.cumsum(wt * tt), np.cumsum(wt * ~tt), npos[r, c], recall_thresholds)
            else:
                out[r, c] = _ap(tps[r], fps[r], npos[r, c], recall_thresholds)
    return out


def _spelled_out(w: np.ndarray, runs: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """The detection sequence of one weighted set: (index into score order, weight) per step; a
    tied run drawn ``w`` times is its pattern ``w`` times over, each step of weight 1."""
    idx, wt = [], []
    at = 0
    for a, z in runs:
        idx.append(np.arange(at, a))
        wt.append(w[at:a])
        n = int(w[a])
        idx.append(np.tile(np.arange(a, z), n))
        wt.append(np.ones((z - a) * n))
        at = z
    idx.append(np.arange(at, len(w)))
    wt.append(w[at:])
    return np.concatenate(idx).astype(np.int64), np.concatenate(wt)


def bootstrap(
    rec: Records, recall_thresholds: Sequence[float], resamples: int, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """(per-class AP (B, K), "All" (B,): the mean over classes with ground truth in each set) of
    ``resamples`` image sets drawn with replacement (numpy's PCG64 seeded with ``seed``)."""
    n = rec.n_gt.shape[0]
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, n, size=(resamples, n))
    weights = np.zeros((resamples, n))
    np.add.at(weights, (np.repeat(np.arange(resamples), n), draws.ravel()), 1.0)
    ap = ap_of_weights(rec, weights, np.asarray(recall_thresholds, np.float64))
    all_ = np.array([np.nan if np.isnan(row).all() else float(np.nanmean(row)) for row in ap])
    return ap, all_


def interval(samples: np.ndarray, level: float = LEVEL) -> list[float] | None:
    """The percentile interval [lo, hi] of ``samples`` (NaNs left out); None without samples."""
    s = samples[~np.isnan(samples)]
    if len(s) == 0:
        return None
    lo, hi = np.percentile(s, [50 * (1 - level), 50 * (1 + level)])
    return [round(float(lo), 6), round(float(hi), 6)]
