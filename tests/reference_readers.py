"""The other tools' own readers, for the differential tests: Ultralytics' label and ``data.yaml``
readers and labelme's ``LabelFile``, installed by ``make test`` into ``.venv/reference``
(tests/reference/requirements.txt) and put on ``sys.path`` only here, so momaviz never imports them.

labelme's package imports its GUI toolkit (PyQt5) and model runtime (onnxruntime) when it loads;
reading a file calls neither, so they are empty stand-ins here and ``LabelFile`` runs as it is.
Where the readers are missing the tests skip, except under CI (``CI`` set), where they fail.
"""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
import types
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

REFERENCE = Path(__file__).resolve().parents[1] / ".venv" / "reference"

# per format: files generated, read alike, refused by both (or by momaviz where the reading is
# ambiguous); printed at the end of the run (conftest.pytest_terminal_summary)
COUNTS: dict[str, Counter] = {}


def count(fmt: str, outcome: str) -> None:
    COUNTS.setdefault(fmt, Counter())[outcome] += 1


def _need(what: str) -> None:
    msg = f"{what} is not installed in {REFERENCE} (make test installs tests/reference/requirements.txt)"
    if os.environ.get("CI"):
        pytest.fail(msg)
    pytest.skip(msg)


def _on_path() -> None:
    if not REFERENCE.is_dir():
        _need("the reference readers")
    if str(REFERENCE) not in sys.path:
        sys.path.append(str(REFERENCE))  # after the venv: numpy, torch, cv2 and Pillow stay the project's
    if "YOLO_CONFIG_DIR" not in os.environ:  # one settings folder a process, removed at its exit
        folder = tempfile.mkdtemp(prefix="ultralytics-settings-")
        atexit.register(shutil.rmtree, folder, True)
        os.environ["YOLO_CONFIG_DIR"] = folder
    os.environ.setdefault("YOLO_OFFLINE", "1")


def ultralytics() -> Any:
    """``ultralytics.data.utils`` (``verify_image_label``, ``exif_size``, ``img2label_paths``) with
    ``check_class_names`` of ``ultralytics.nn.autobackend`` as an attribute."""
    _on_path()
    try:
        from ultralytics.data import utils
        from ultralytics.nn.autobackend import check_class_names
    except ImportError as e:
        _need(f"ultralytics ({e})")
    utils.check_class_names_ = check_class_names
    return utils


def labelme_orient(image: Any) -> Any:
    """labelme's ``utils.apply_exif_orientation``: a PIL image as labelme shows a photo it opens."""
    labelme_label_file()
    return sys.modules["labelme.utils"].apply_exif_orientation(image=image)


def labelme_label_file() -> Any:
    """labelme's ``LabelFile`` class (``LabelFile(path)`` reads a file as labelme opens it)."""
    _on_path()
    if "labelme._label_file" not in sys.modules:
        stubs = ("onnxruntime", "PyQt5", "PyQt5.QtCore", "PyQt5.QtGui", "PyQt5.QtWidgets")
        added = [n for n in stubs if n not in sys.modules]
        for name in added:
            sys.modules[name] = types.ModuleType(name)
        qt = sys.modules["PyQt5"]
        for sub in ("QtCore", "QtGui", "QtWidgets"):
            setattr(qt, sub, sys.modules[f"PyQt5.{sub}"])
        try:
            import labelme._label_file  # noqa: F401
        except ImportError as e:
            _need(f"labelme ({e})")
        finally:  # gone again once labelme holds them: other code asks whether such modules exist
            for name in added:
                sys.modules.pop(name, None)
    return sys.modules["labelme._label_file"].LabelFile
