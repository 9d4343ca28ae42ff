"""Image files as every tool people annotate with shows them: upright.

A phone stores a photo's pixels as the sensor read them and says in EXIF how to turn them (tag
0x0112, ``Orientation``, 1-8). LabelMe, Ultralytics, OpenCV's ``imread``, CVAT and Pillow's
``ImageOps.exif_transpose`` all show the photo turned, and annotations made on it are in that
upright frame. Every place momaviz reads an image goes through this module, so sizes, pixels and
what a recording draws are in the same frame (docs/datasets.md, "How files are read").

The orientation is read with Pillow (it parses the header only); the pixels are decoded by OpenCV
with its own EXIF handling switched off and turned here, so the result does not depend on which
OpenCV release applies EXIF to which format.
"""

from __future__ import annotations

import io
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import DatasetError

if TYPE_CHECKING:
    from PIL.Image import Image as PilImage

ORIENTATION_TAG = 0x0112  # EXIF Orientation (274)


class Orientation(IntEnum):
    """EXIF orientation: how the stored pixels are turned to be seen upright."""

    NORMAL = 1
    MIRROR = 2  # left-right
    ROTATE_180 = 3
    FLIP = 4  # top-bottom
    TRANSPOSE = 5  # rows and columns swapped (mirrored about the main diagonal)
    ROTATE_CW = 6  # the stored image turned 90 degrees clockwise to be upright
    TRANSVERSE = 7
    ROTATE_CCW = 8  # turned 90 degrees counter-clockwise

    @property
    def swaps(self) -> bool:
        """Whether the upright image's width is the stored image's height."""
        return self >= Orientation.TRANSPOSE


def _orientation_of(im: PilImage) -> Orientation:
    try:
        value = im.getexif().get(ORIENTATION_TAG, 1)
    except Exception:  # an EXIF block Pillow cannot parse: no orientation, as Pillow shows it
        return Orientation.NORMAL
    return Orientation(value) if isinstance(value, int) and 1 <= value <= 8 else Orientation.NORMAL


def orientation(path: str | Path) -> Orientation:
    """The EXIF orientation of an image file (``NORMAL`` when it has none or an unreadable one)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return _orientation_of(im)
    except Exception:
        raise DatasetError(f"{path}: image cannot be read") from None


def sizes(path: str | Path) -> tuple[tuple[int, int], tuple[int, int], Orientation]:
    """``((w, h) upright, (w, h) as stored, orientation)`` of an image file, from its header."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            w, h = im.size
            o = _orientation_of(im)
    except Exception:
        raise DatasetError(f"{path}: image cannot be read") from None
    return ((h, w) if o.swaps else (w, h)), (w, h), o


def size(path: str | Path) -> tuple[int, int]:
    """(width, height) of the image as it is shown upright (the stored size turned by EXIF)."""
    return sizes(path)[0]


def turn(pixels: np.ndarray, o: Orientation) -> np.ndarray:
    """(H, W, ...) stored pixels -> the upright view (a view where numpy allows, not a copy);
    the same transform as ``PIL.ImageOps.exif_transpose``."""
    if o is Orientation.MIRROR:
        return pixels[:, ::-1]
    if o is Orientation.ROTATE_180:
        return pixels[::-1, ::-1]
    if o is Orientation.FLIP:
        return pixels[::-1]
    if o is Orientation.TRANSPOSE:
        return pixels.swapaxes(0, 1)
    if o is Orientation.ROTATE_CW:
        return pixels[::-1].swapaxes(0, 1)
    if o is Orientation.TRANSVERSE:
        return pixels[::-1, ::-1].swapaxes(0, 1)
    if o is Orientation.ROTATE_CCW:
        return pixels[:, ::-1].swapaxes(0, 1)
    return pixels


def decode_rgb(raw: bytes, name: str | Path) -> np.ndarray:
    """An encoded image's bytes -> (H, W, 3) uint8 RGB, upright; ``DatasetError`` naming ``name``."""
    return np.ascontiguousarray(turn(decode_stored_rgb(raw, name), orientation_of_bytes(raw)))


def orientation_of_bytes(raw: bytes) -> Orientation:
    """The EXIF orientation of an encoded image (``NORMAL`` when it has none or is unreadable)."""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(raw)) as im:
            return _orientation_of(im)
    except Exception:
        return Orientation.NORMAL


def decode_stored_rgb(raw: bytes, name: str | Path) -> np.ndarray:
    """An encoded image's pixels as stored, (H, W, 3) uint8 RGB, its orientation tag not applied
    (what labelme shows of an image embedded in its JSON)."""
    import cv2

    bgr = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    if bgr is None:
        raise DatasetError(f"{name}: image cannot be read")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def read_rgb(path: str | Path) -> np.ndarray:
    """An image file -> (H, W, 3) uint8 RGB, upright; ``DatasetError`` naming the file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError:
        raise DatasetError(f"{path}: image cannot be read") from None
    return decode_rgb(raw, path)


def read_rgba(path: str | Path) -> np.ndarray | None:
    """An image file with an alpha channel -> (H, W, 4) uint8 RGBA, upright; ``None`` when it has
    no alpha channel; ``DatasetError`` naming the file when it cannot be read."""
    import cv2

    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError:
        raise DatasetError(f"{path}: image cannot be read") from None
    img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED)  # (no EXIF applied)
    if img is None:
        raise DatasetError(f"{path}: image cannot be read")
    if img.ndim != 3 or img.shape[2] != 4:
        return None
    return np.ascontiguousarray(turn(cv2.cvtColor(img, cv2.COLOR_BGRA2RGBA), orientation_of_bytes(raw)))


def encode_upright(rgb: np.ndarray, like: str) -> bytes:
    """(H, W, 3) uint8 RGB -> the bytes of a file of the format of suffix ``like`` with no
    orientation tag: JPEG at quality 95 with full-resolution colour (4:4:4, so a second encoding
    loses little), other formats as OpenCV writes them (PNG lossless)."""
    import cv2

    bgr = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    ext = like.lower() if like.lower() in (".png", ".bmp", ".tif", ".tiff", ".webp") else ".jpg"
    try:
        params = [
            cv2.IMWRITE_JPEG_QUALITY,
            95,
            cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
            cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444,
        ]
        ok, buf = cv2.imencode(ext, bgr, params if ext == ".jpg" else [])
    except cv2.error:
        ok = False
    if not ok:
        raise DatasetError(f"cannot encode an image as {like}")
    return buf.tobytes()


def display_bytes(raw: bytes, name: str | Path) -> bytes:
    """What a viewer is given to show an image file: its bytes as they are when no turn is needed,
    else the upright pixels encoded again (a viewer need not apply EXIF; the boxes are upright)."""
    if orientation_of_bytes(raw) is Orientation.NORMAL:
        return raw  # (also an image Pillow cannot read: the viewer says what it can)
    return encode_upright(decode_rgb(raw, name), Path(str(name)).suffix)


def size_mismatch(
    upright: tuple[int, int], stored: tuple[int, int], o: Orientation, said: tuple[int, int]
) -> str:
    """The sentence for an image whose annotated ``said`` (w, h) is not its upright size; a file
    sized in the stored frame of a turned photo is told apart (its annotations would be turned)."""
    if o.swaps and said == stored != upright:
        return (
            f"annotations say {said[0]}x{said[1]}, the stored size of a photo whose EXIF orientation "
            f"{int(o)} shows it {upright[0]}x{upright[1]} (as LabelMe, Ultralytics, OpenCV and Pillow show "
            "it): annotated on the unturned pixels? Turn the pixels and drop the tag, or annotate it upright"
        )
    return f"image is {upright[0]}x{upright[1]}, annotations say {said[0]}x{said[1]}"
