import os
import pickle

import pytest
import torch

from momaviz.errors import CheckpointError
from momaviz.models.build import build_model
from momaviz.models.checkpoint import load_checkpoint, save_checkpoint
from momaviz.models.config import ModelConfig
from momaviz.training.meta import TrainingMeta

from ..conftest import TINY, assert_one_line_error, run_cli


@pytest.fixture
def saved(tmp_path):
    cfg = ModelConfig(**TINY)
    model = build_model(cfg).eval()
    p = tmp_path / "m.pt"
    save_checkpoint(p, model, cfg, TrainingMeta(epochs=1, batch_size=2, train_seconds=3.0))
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
    assert ck.config == cfg and ck.meta.epochs == 1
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


def test_a_checkpoint_of_the_previous_version_reads_its_metadata_typed(tmp_path):
    """The metadata block as momaviz wrote it before it was typed (a plain dict, nulls, the resume
    state): read into ``TrainingMeta``, the resume state included; one that does not fit is one
    line naming the file and the field."""
    cfg = ModelConfig(**TINY)
    old = {
        "momaviz_version": "0.1.0", "epochs": 0.5, "epochs_planned": 1, "batch_size": 2, "iterations": 2,
        "train_seconds": 1.4, "peak_gpu_memory_bytes": None, "device": "cpu", "world_size": 1,
        "options": {"optimizer": "sgd", "lr": 0.001}, "recipe": "default", "pretrained": None,
        "loss_history": [{"epoch": 1, "iterations": 2, "train_loss": 19.8, "val_s1_loss": 19.4}],
        "train_state": {"epoch": 1, "iteration": 2, "seconds": 1.4,
                        "history": [{"epoch": 1, "iterations": 2, "train_loss": 19.8}]},
        "a_field_of_a_later_version": 1,
    }  # fmt: skip
    p = tmp_path / "old.pt"
    torch.save({"format": "momaviz-checkpoint", "format_version": 1, "config": cfg.to_json(), "meta": old,
                "state_dict": {}}, p)  # fmt: skip
    meta = load_checkpoint(p).meta
    assert meta.iterations == 2 and meta.option("optimizer") == "sgd" and meta.pretrained is None
    assert meta.train_state is not None and meta.train_state.iteration == 2
    assert meta.train_state.history[0].val_s1_loss is None
    old["loss_history"] = [{"epoch": "one", "train_loss": 1.0}]
    torch.save({"format": "momaviz-checkpoint", "format_version": 1, "config": cfg.to_json(), "meta": old,
                "state_dict": {}}, p)  # fmt: skip
    code, _, err = run_cli("eval", tmp_path, "--checkpoint", p, "-o", tmp_path / "r.json")
    assert_one_line_error(code, err, 2, "old.pt: its training metadata does not read")
    assert "$.loss_history[0].epoch" in err
