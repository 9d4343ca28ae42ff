import os
import pickle

import pytest
import torch

from momaviz.errors import CheckpointError
from momaviz.models.build import build_model
from momaviz.models.checkpoint import load_checkpoint, save_checkpoint
from momaviz.models.config import ModelConfig

from ..conftest import TINY, assert_one_line_error, run_cli


@pytest.fixture
def saved(tmp_path):
    cfg = ModelConfig(**TINY)
    model = build_model(cfg).eval()
    p = tmp_path / "m.pt"
    save_checkpoint(p, model, cfg, {"epochs": 1, "batch_size": 2, "train_seconds": 3.0})
    return p, cfg, model


def _edited(saved, tmp_path, edit) -> object:
    data = torch.load(saved[0], weights_only=True)
    edit(data)
    p = tmp_path / "edited.pt"
    torch.save(data, p)
    return p


def test_checkpoint_round_trip_gives_the_same_model(saved):
    p, cfg, model = saved
    ck = load_checkpoint(p)
    assert ck.config == cfg and ck.meta["epochs"] == 1
    x = [torch.rand(3, 64, 80)]
    with torch.no_grad():
        assert torch.equal(model(x)[0]["objects"]["scores"], ck.model()(x)[0]["objects"]["scores"])


def test_a_checkpoint_of_another_kind_is_refused(saved):
    with pytest.raises(CheckpointError, match="expected maskrcnn"):
        load_checkpoint(saved[0], expect=ModelConfig(kind="maskrcnn", category="objects", **TINY))


def test_a_checkpoint_for_other_classes_is_refused(saved, tmp_path):
    p = _edited(saved, tmp_path, lambda d: d["meta"].update(taxonomy={"objects": ["spoon"]}))
    with pytest.raises(CheckpointError, match="other classes"):
        load_checkpoint(p)


def test_weights_of_another_architecture_do_not_fit(saved, tmp_path):
    p = _edited(saved, tmp_path, lambda d: d["config"].update(backbone="mobilenet_v3_large"))
    with pytest.raises(CheckpointError, match="do not fit"):
        load_checkpoint(p).model()


def test_a_pickle_that_would_run_code_is_refused_not_executed(tmp_path):
    class Evil:
        def __reduce__(self):
            return (os.system, ("touch " + str(tmp_path / "pwned"),))

    (tmp_path / "evil.pt").write_bytes(pickle.dumps({"format": "momaviz-checkpoint", "x": Evil()}))
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "evil.pt")
    assert not (tmp_path / "pwned").exists()


def test_a_junk_checkpoint_is_a_one_line_error(tmp_path):
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    code, _, err = run_cli("predict", tmp_path, "--checkpoint", tmp_path / "junk.pt", "-o", tmp_path / "p")
    assert_one_line_error(code, err, 2, "junk.pt", "not a readable checkpoint")
