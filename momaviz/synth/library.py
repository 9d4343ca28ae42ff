"""The built-in procedural foreground library: rendered bottles, cups, hammers and knives.

Every object is a set of named parts; each part has one grasp type and belongs to zero or more
task regions (a task region is the union of its parts). ``PART_TABLE`` is the mapping documented in
docs/datasets.md. Objects are drawn upright at twice the target resolution (polygons filled into a part
label map, shaded and textured per material), posed (rotation, flip, foreshortening), then reduced
to the target resolution with area averaging, which anti-aliases the edges.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass

import cv2
import numpy as np

from ..data.taxonomy import CLASSES, Category
from .foreground import Foreground
from .shapes import Parts, part_polygons

GT = CLASSES[Category.GRASP_TYPES]
TK = CLASSES[Category.TASK_REGIONS]

# kind -> part -> (grasp type, tasks). The knife blade (with its cutting edge) is in no task region.
PART_TABLE: dict[str, dict[str, tuple[str, tuple[str, ...]]]] = {
    "bottle": {
        "cap": ("lateral_tripod", ("use",)),
        "body": ("cylindrical", ("carry", "use")),
        "base": ("precision_disk", ("handover",)),
    },
    "mug": {"body": ("cylindrical", ("use", "handover")), "handle": ("hook", ("carry", "use"))},
    "hammer": {
        "head": ("hook", ("handover",)),
        "shaft": ("cylindrical", ("carry", "use")),
        "grip": ("light_tool", ("carry", "use")),
    },
    "knife": {
        "blade": ("prismatic_4_finger", ()),
        "bolster": ("adducted_thumb", ("handover", "use")),
        "handle": ("light_tool", ("carry", "use")),
    },
    "spray_bottle": {
        "trigger_head": ("hook", ("use",)),
        "body": ("cylindrical", ("carry", "use")),
        "base": ("precision_disk", ("handover",)),
    },
    "wine_glass": {
        "bowl": ("cylindrical", ("use",)),
        "stem": ("prismatic_4_finger", ("carry", "use")),
        "foot": ("precision_disk", ("handover",)),
    },
    "mallet": {"head": ("cylindrical", ("handover",)), "handle": ("light_tool", ("carry", "use"))},
    "guard_knife": {
        "blade": ("prismatic_4_finger", ()),
        "guard": ("adducted_thumb", ("handover", "use")),
        "handle": ("light_tool", ("carry", "use")),
    },
    "cleaver": {
        "blade": ("prismatic_4_finger", ()),
        "bolster": ("adducted_thumb", ("handover",)),
        "handle": ("light_tool", ("carry", "use")),
    },
}
KIND_CLASS = {
    "bottle": "bottle",
    "mug": "cup",
    "hammer": "hammer",
    "knife": "knife",
    "spray_bottle": "bottle",
    "wine_glass": "cup",
    "mallet": "hammer",
    "guard_knife": "knife",
    "cleaver": "knife",
}
STANDARD_KINDS = ("bottle", "mug", "hammer", "knife")
IRREGULAR_KINDS = {
    "bottle": ("spray_bottle",),
    "cup": ("wine_glass",),
    "hammer": ("mallet",),
    "knife": ("guard_knife", "cleaver"),
}

MATERIALS = {
    "plastic": dict(noise=6, spec=0.5, grain=0.0),
    "glass": dict(noise=3, spec=0.9, grain=0.0),
    "ceramic": dict(noise=4, spec=0.6, grain=0.0),
    "wood": dict(noise=8, spec=0.1, grain=28.0),
    "metal": dict(noise=10, spec=0.8, grain=10.0),
    "rubber": dict(noise=5, spec=0.15, grain=0.0),
}


@dataclass(frozen=True)
class ObjectSpec:
    """A physical object of the library: ``kind`` + shape/colour parameters drawn from ``seed``."""

    object_id: str
    kind: str
    object_set: str  # standard | irregular
    seed: int

    @property
    def class_name(self) -> str:
        return KIND_CLASS[self.kind]


@dataclass(frozen=True)
class Pose:
    angle: float  # degrees, counter-clockwise
    flip: bool
    squash: float  # foreshortening along the object's long axis, 0.7..1
    light: float  # -1 (light from the left) .. 1


def stable_seed(*parts: object) -> int:
    return int.from_bytes(hashlib.sha256("/".join(map(str, parts)).encode()).digest()[:8], "little")


def _colour(rng: np.random.Generator, material: str) -> tuple[int, int, int]:
    if material == "wood":
        base = np.array([120, 80, 45]) * rng.uniform(0.7, 1.3)
    elif material == "metal":
        base = np.array([160, 165, 170]) * rng.uniform(0.7, 1.15)
    elif material == "rubber":
        base = np.array(rng.choice([[40, 40, 45], [150, 30, 30], [30, 60, 140], [200, 140, 20]]))
    elif material == "glass":
        base = np.array(rng.choice([[90, 160, 90], [150, 110, 60], [170, 200, 215], [60, 110, 80]]))
    else:
        base = rng.uniform(40, 230, 3)
    return tuple(int(v) for v in np.clip(base, 0, 255))  # type: ignore[return-value]


def _shade(
    mask: np.ndarray, colour: tuple[int, int, int], material: str, rng: np.random.Generator, light: float
) -> tuple[np.ndarray, tuple[slice, slice]] | None:
    """Shaded, textured colour of one part on its box: ((h, w, 3) float32, zero outside ``mask``;
    the (rows, cols) slices of that box), or None for an empty part. Work is done on the box only."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    x0, x1, y0, y1 = int(xs.min()), int(xs.max()) + 1, int(ys.min()), int(ys.max()) + 1
    box = (slice(y0, y1), slice(x0, x1))
    mask = mask[box]
    h, w = mask.shape
    horizontal = w > 1.6 * h
    if horizontal:
        t = np.broadcast_to(np.linspace(0, 1, h, dtype=np.float32)[:, None], (h, w))
    else:
        t = np.broadcast_to(np.linspace(0, 1, w, dtype=np.float32)[None, :], (h, w))
    m = MATERIALS[material]
    centre = 0.5 - 0.2 * light
    shade = 0.35 + 0.65 * np.maximum(np.sin(np.pi * t), 0) ** 0.6 * (1 - 0.25 * (t - centre))
    spec = m["spec"] * np.exp(-((t - (centre - 0.15)) ** 2) / 0.004)
    img = np.asarray(colour, np.float32)[None, None, :] * shade[..., None] + (255 * 0.6) * spec[..., None]
    if m["grain"]:
        n_along = w if horizontal else h
        phase = rng.uniform(0, 6.28)
        freq = rng.uniform(0.05, 0.12)
        wob = cv2.resize(rng.normal(0, 1, (1, 8)).astype(np.float32), (max(w, h), 1))[0] * 3
        along = np.arange(n_along, dtype=np.float32)
        across = np.arange(h if horizontal else w, dtype=np.float32)
        g = np.sin(across[:, None] * freq * 4 + phase + wob[None, :n_along] + 0.02 * along[None, :])
        img += (m["grain"] * 0.5) * (g if horizontal else g.T)[..., None]
    small = rng.normal(0, m["noise"], (max(h // 6, 1), max(w // 6, 1))).astype(np.float32)
    img += cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)[..., None]
    dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3)
    img *= np.clip(0.55 + dist / 6.0, 0, 1)[..., None]
    img[~mask] = 0
    return img, box


def _painted(
    spec: ObjectSpec, parts: Parts, light: float, ss: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The upright object: colour (H, W, 3) float32, alpha (H, W) float32 0..255 (anti-aliased
    edges when not supersampled) and the part labels (H, W) uint8 (1-based, in ``parts`` order)."""
    rng = np.random.default_rng(spec.seed + 1)
    pts = np.concatenate([p for _, polys, _ in parts for p in polys])
    pad = 4 * ss
    W = int(np.ceil(pts[:, 0].max())) + pad
    H = int(np.ceil(pts[:, 1].max())) + pad
    label = np.zeros((H, W), np.uint8)
    for i, (_, polys, _) in enumerate(parts, start=1):
        cv2.fillPoly(label, [np.round(p).astype(np.int32) for p in polys], i)
    colours = {mat: _colour(np.random.default_rng(spec.seed + 7 + j), mat) for j, mat in enumerate(MATERIALS)}
    rgb = np.zeros((H, W, 3), np.float32)
    for i, (_name, _, mat) in enumerate(parts, start=1):
        shaded = _shade(label == i, colours[mat], mat, rng, light)
        if shaded is not None:
            rgb[shaded[1]] += shaded[0]
    if spec.kind == "bottle":  # a printed label band on the body
        bi = [n for n, _, _ in parts].index("body") + 1
        ys, xs = np.nonzero(label == bi)
        y0 = int(ys.min() + (ys.max() - ys.min()) * 0.45)
        band = np.zeros_like(label, bool)
        band[y0 : y0 + int((ys.max() - ys.min()) * 0.3)] = True
        band &= label == bi
        lab_col = np.asarray(_colour(np.random.default_rng(spec.seed + 99), "plastic"), np.float32)
        rgb[band] = rgb[band] * 0.3 + lab_col * 0.7
    if ss != 1:
        return rgb, (label > 0).astype(np.float32) * 255, label
    aa = np.zeros((H, W), np.uint8)
    cv2.fillPoly(aa, [np.round(p * 16).astype(np.int32) for _, polys, _ in parts for p in polys], 255,
                 cv2.LINE_AA, shift=4)  # fmt: skip
    # spread the colour two pixels past the hard label edge so the soft alpha fringe is not dark
    rgb = np.where((label > 0)[..., None], rgb, cv2.dilate(rgb, np.ones((5, 5), np.uint8)))
    return rgb, aa.astype(np.float32), label


def _posed(
    rgb: np.ndarray, alpha: np.ndarray, label: np.ndarray, pose: Pose, ss: int
) -> tuple[np.ndarray, ...]:
    """Colour, alpha and labels in ``pose`` (foreshortening along y, flip, rotation: one affine,
    linear for colour and alpha, nearest for labels), reduced ``ss`` times, cropped to the object,
    the colour straight (not premultiplied) again."""
    H, W = label.shape
    c = np.array([W / 2, H / 2])
    A = np.array([[1.0, 0, 0], [0, pose.squash, 0]])
    A[:, 2] = c - A[:, :2] @ c
    if pose.flip:
        A = np.array([[-1.0, 0, W], [0, 1, 0]]) @ np.vstack([A, [0, 0, 1]])
    R = cv2.getRotationMatrix2D((W / 2, H / 2), pose.angle, 1.0)
    M = R @ np.vstack([A, [0, 0, 1]])
    corners = np.array([[0, 0, 1], [W, 0, 1], [0, H, 1], [W, H, 1]], np.float64) @ M.T
    mn, mx = corners.min(0), corners.max(0)
    M[:, 2] -= mn
    size = (int(np.ceil(mx[0] - mn[0])), int(np.ceil(mx[1] - mn[1])))
    rgb_s = cv2.warpAffine(rgb, M, size, flags=cv2.INTER_LINEAR)
    a_s = cv2.warpAffine(alpha, M, size, flags=cv2.INTER_LINEAR)
    lab_s = cv2.warpAffine(label, M, size, flags=cv2.INTER_NEAREST)
    if ss != 1:
        out = (size[0] // ss, size[1] // ss)
        rgb_s = cv2.resize(rgb_s, out, interpolation=cv2.INTER_AREA)
        a_s = cv2.resize(a_s, out, interpolation=cv2.INTER_AREA)
        lab_s = cv2.resize(lab_s, out, interpolation=cv2.INTER_NEAREST)
    ys, xs = np.nonzero(a_s >= 128)
    x0, x1, y0, y1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
    rgb_s, a_s, lab_s = rgb_s[y0:y1, x0:x1], a_s[y0:y1, x0:x1], lab_s[y0:y1, x0:x1]
    if ss == 2:  # area averaging premultiplied the colour by coverage: divide it back out (straight alpha)
        rgb_s = rgb_s / np.maximum(a_s[..., None] / 255, 1e-3)
    return rgb_s, a_s, lab_s


def render(spec: ObjectSpec, pose: Pose, pose_id: str, resolution: float = 1.0) -> Foreground:
    """Render ``spec`` in ``pose``; ``resolution`` 1.0 gives objects of about 300-750 px.

    Small renders (resolution < 0.5) are drawn at 2x and area-averaged; larger ones are drawn once
    with anti-aliased polygon edges in the alpha channel (4x less work, same look at that size)."""
    ss = 2 if resolution < 0.5 else 1  # supersampling factor
    parts = part_polygons(spec.kind, spec.seed, 230.0 * resolution * ss)
    rgb_s, a_s, lab_s = _posed(*_painted(spec, parts, pose.light, ss), pose, ss)
    rgba = np.dstack([np.clip(rgb_s, 0, 255), a_s]).astype(np.uint8)
    obj = a_s >= 128
    table = PART_TABLE[spec.kind]
    layers: dict[Category, list[tuple[int, np.ndarray]]] = {
        Category.OBJECTS: [(CLASSES[Category.OBJECTS].index(spec.class_name), obj)],
        Category.GRASP_TYPES: [],
        Category.TASK_REGIONS: [],
    }
    part_masks = {}
    for i, (name, _, _) in enumerate(parts, start=1):
        m = (lab_s == i) & obj
        part_masks[name] = m
        layers[Category.GRASP_TYPES].append((GT.index(table[name][0]), m))
    for t in TK:
        members = [part_masks[n] for n, (_, tasks) in table.items() if t in tasks]
        if members:
            layers[Category.TASK_REGIONS].append((TK.index(t), np.logical_or.reduce(members)))
    return Foreground(spec.object_id, pose_id, spec.object_set, np.ascontiguousarray(rgba), layers)


# ----------------------------------------------------------------------------------- the library

OBJECT_CLASSES = CLASSES[Category.OBJECTS]


@dataclass(frozen=True)
class LibraryEntry:
    spec: ObjectSpec
    role: str  # "train" (Train-S/Val-S1/Val-S2), "test" (Test-S) or "irregular" (Test-I)
    train_poses: tuple[Pose, ...]
    val_poses: tuple[Pose, ...]


def _pose(seed: int) -> Pose:
    r = np.random.default_rng(seed)
    return Pose(
        angle=float(r.uniform(-180, 180)),
        flip=bool(r.random() < 0.5),
        squash=float(r.uniform(0.7, 1.0)),
        light=float(r.uniform(-1, 1)),
    )


@functools.lru_cache(maxsize=8)
def build_library(
    seed: int = 0,
    train_objects: int = 8,
    test_objects: int = 3,
    irregular_objects: int = 6,
    train_poses: int = 6,
    val_poses: int = 2,
) -> tuple[LibraryEntry, ...]:
    """The object list: per class ``train_objects`` standard objects (Train-S, Val-S1, Val-S2),
    ``test_objects`` unseen standard objects (Test-S) and ``irregular_objects`` irregular ones (Test-I).
    Training objects get ``train_poses`` poses for Train-S/Val-S1 and ``val_poses`` other poses for Val-S2;
    test objects get ``train_poses`` poses."""
    entries = []
    for cls in OBJECT_CLASSES:
        std_kind = {"bottle": "bottle", "cup": "mug", "hammer": "hammer", "knife": "knife"}[cls]
        groups = [
            ("train", std_kind, "standard", train_objects),
            ("test", std_kind, "standard", test_objects),
        ]
        for role, kind, oset, n in groups:
            for j in range(n):
                oid = f"{cls}-{role}-{j:02d}"
                spec = ObjectSpec(oid, kind, oset, stable_seed(seed, oid) % (2**31))
                poses = tuple(
                    _pose(stable_seed(seed, oid, "pose", p)) for p in range(train_poses + val_poses)
                )
                vp = poses[train_poses:] if role == "train" else ()
                entries.append(LibraryEntry(spec, role, poses[:train_poses], vp))
        kinds = IRREGULAR_KINDS[cls]
        for j in range(irregular_objects):
            kind = kinds[j % len(kinds)]
            oid = f"{cls}-irregular-{j:02d}"
            spec = ObjectSpec(oid, kind, "irregular", stable_seed(seed, oid) % (2**31))
            poses = tuple(_pose(stable_seed(seed, oid, "pose", p)) for p in range(train_poses))
            entries.append(LibraryEntry(spec, "irregular", poses, ()))
    return tuple(entries)
