"""Part geometry of the built-in objects: each kind's upright part polygons, drawn from its seed."""

from __future__ import annotations

import numpy as np


def _rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _arc(cx: float, cy: float, rx: float, ry: float, a0: float, a1: float, n: int = 24) -> np.ndarray:
    t = np.linspace(np.radians(a0), np.radians(a1), n)
    return np.stack([cx + rx * np.cos(t), cy + ry * np.sin(t)], axis=1)


# (part name, polygons in pixels, material), drawn in list order
Parts = list[tuple[str, list[np.ndarray], str]]


def _bottle(r: np.random.Generator, k: str) -> Parts:
    """A bottle or spray bottle: cap or trigger head, body, base."""
    h = r.uniform(2.4, 3.0)
    bw = r.uniform(0.7, 1.0)
    nw = bw * r.uniform(0.32, 0.45)
    cx = bw / 2 + 0.05
    if k == "bottle":
        ch = r.uniform(0.18, 0.28)
        top = [("cap", [_rect(cx - nw / 2 - 0.02, 0, cx + nw / 2 + 0.02, ch)], "plastic")]
    else:
        ch = r.uniform(0.45, 0.6)
        head = np.array(
            [
                [cx - nw / 2, ch],
                [cx - nw / 2, 0.1],
                [cx + nw * 1.6, 0.0],
                [cx + nw * 1.7, 0.12],
                [cx + nw / 2, 0.2],
                [cx + nw / 2 + 0.05, ch * 0.8],
                [cx + nw / 2, ch],
            ]
        )
        top = [("trigger_head", [head], "plastic")]
    sh = ch + r.uniform(0.25, 0.45)
    base_h = r.uniform(0.12, 0.18)
    body = np.concatenate(
        [
            [[cx - nw / 2, ch], [cx + nw / 2, ch]],
            _arc(cx + nw / 2, sh, bw / 2 - nw / 2, sh - ch, -90, 0, 10),
            [[cx + bw / 2, h - base_h], [cx - bw / 2, h - base_h]],
            _arc(cx - nw / 2, sh, bw / 2 - nw / 2, sh - ch, 180, 270, 10),
        ]
    )
    base = _rect(cx - bw / 2, h - base_h, cx + bw / 2, h)
    mat = "glass" if k == "bottle" and r.random() < 0.5 else "plastic"
    parts = top + [("body", [body], mat), ("base", [base], mat)]
    return parts


def _mug(r: np.random.Generator, k: str) -> Parts:
    """A mug: handle and body."""
    w, h = r.uniform(0.9, 1.2), r.uniform(0.9, 1.3)
    body = np.concatenate([[[0.05, 0.05], [0.05 + w, 0.05]], _arc(0.05 + w / 2, h, w / 2, 0.08, 0, 180, 12)])
    hy, hr = 0.05 + h * 0.45, h * r.uniform(0.28, 0.36)
    outer = _arc(0.05 + w - 0.05, hy, hr * 1.1, hr, -80, 80, 20)
    inner = _arc(0.05 + w - 0.05, hy, hr * 0.62, hr * 0.55, 80, -80, 20)
    parts = [("handle", [np.concatenate([outer, inner])], "ceramic"), ("body", [body], "ceramic")]
    return parts


def _wine_glass(r: np.random.Generator, k: str) -> Parts:
    """A wine glass: bowl, stem, foot."""
    bw, bh = r.uniform(0.7, 0.9), r.uniform(0.8, 1.0)
    cx = 0.55
    bowl = np.concatenate(
        [
            [[cx - bw / 2, 0.05], [cx + bw / 2, 0.05]],
            _arc(cx, 0.05 + bh * 0.4, bw / 2, bh * 0.6, 0, 180, 20),
        ]
    )
    sh = r.uniform(0.8, 1.1)
    top = 0.05 + bh
    stem = _rect(cx - 0.05, top - 0.02, cx + 0.05, top + sh)
    foot = np.concatenate(
        [
            [[cx - 0.05, top + sh], [cx + 0.05, top + sh]],
            [[cx + 0.4, top + sh + 0.1], [cx - 0.4, top + sh + 0.1]],
        ]
    )
    parts = [("bowl", [bowl], "glass"), ("stem", [stem], "glass"), ("foot", [foot], "glass")]
    return parts


def _hammer(r: np.random.Generator, k: str) -> Parts:
    """A hammer (head, shaft, grip) or mallet (head, handle)."""
    L = r.uniform(2.6, 3.2)
    hw = r.uniform(0.16, 0.22)
    cx = 0.7
    if k == "hammer":
        head = np.array(
            [
                [cx - 0.55, 0.05],
                [cx + 0.35, 0.05],
                [cx + 0.7, 0.12],
                [cx + 0.72, 0.2],
                [cx + 0.35, 0.28],
                [cx - 0.55, 0.3],
                [cx - 0.6, 0.17],
            ]
        )
        hb, mats = 0.3, ("metal", "wood", "rubber")
        parts = [("head", [head], mats[0])]
    else:
        head = np.concatenate(
            [_arc(cx - 0.45, 0.3, 0.08, 0.25, 90, 270, 10), _arc(cx + 0.45, 0.3, 0.08, 0.25, -90, 90, 10)]
        )
        hb, mats = 0.55, ("wood", "wood", "wood")
        parts = [("head", [head], "rubber" if r.random() < 0.5 else "wood")]
    if k == "hammer":
        split = hb + (L - hb) * r.uniform(0.45, 0.6)
        parts += [
            ("shaft", [_rect(cx - hw / 2, hb - 0.02, cx + hw / 2, split)], mats[1]),
            ("grip", [_rect(cx - hw / 2 - 0.03, split, cx + hw / 2 + 0.03, L)], mats[2]),
        ]
    else:
        parts += [("handle", [_rect(cx - hw / 2, hb - 0.02, cx + hw / 2, L)], "wood")]
    return parts


def _knife(r: np.random.Generator, k: str) -> Parts:
    """A knife: blade, guard or bolster, handle."""
    L = r.uniform(2.6, 3.2)
    cx = 0.45
    bw = r.uniform(0.22, 0.3) if k != "cleaver" else r.uniform(0.6, 0.8)
    hw = r.uniform(0.16, 0.22)
    blade_len = L * r.uniform(0.55, 0.62)
    tip = 0.05
    if k == "cleaver":
        blade = _rect(cx - hw / 2, tip, cx - hw / 2 + bw, tip + blade_len)
    else:
        blade = np.array(
            [
                [cx - hw / 2, tip + 0.3],
                [cx - hw / 2 + bw * 0.3, tip],
                [cx - hw / 2 + bw, tip + 0.25],
                [cx - hw / 2 + bw, tip + blade_len],
                [cx - hw / 2, tip + blade_len],
            ]
        )
    bt = tip + blade_len
    if k == "guard_knife":
        guard = _rect(cx - hw / 2 - 0.12, bt, cx + hw / 2 + 0.12 + (bw - hw), bt + 0.1)
        second = ("guard", [guard], "metal")
        ht = bt + 0.1
    else:
        bol = _rect(cx - hw / 2, bt, cx - hw / 2 + max(bw, hw), bt + 0.18)
        second = ("bolster", [bol], "metal")
        ht = bt + 0.18
    handle = np.concatenate(
        [[[cx - hw / 2, ht], [cx + hw / 2, ht]], _arc(cx, L - 0.08, hw / 2, 0.08, 0, 180, 10)]
    )
    parts = [
        ("blade", [blade], "metal"),
        second,
        ("handle", [handle], "wood" if r.random() < 0.6 else "rubber"),
    ]
    return parts


_FAMILY = {"bottle": _bottle, "spray_bottle": _bottle, "mug": _mug, "wine_glass": _wine_glass,
           "hammer": _hammer, "mallet": _hammer}  # fmt: skip


def part_polygons(kind: str, seed: int, u: float) -> Parts:
    """Upright part polygons of an object of ``kind`` drawn from ``seed`` (unit ``u`` = pixels per
    shape unit), in drawing order; every other kind is a knife."""
    parts = _FAMILY.get(kind, _knife)(np.random.default_rng(seed), kind)
    return [(name, [p * u for p in polys], mat) for name, polys, mat in parts]
