"""The model families: what each configuration and checkpoint is, what it produces, and that every
family has a trainer in the train job (the job never branches on a model's name)."""

import torch

from momaviz.data.taxonomy import Category
from momaviz.models.config import FCNConfig, ModelConfig, ModelKind
from momaviz.models.family import Family, Produces, checkpoint_family, family_of
from momaviz.models.fcn import ResNet34FCN, save_fcn
from momaviz.pipelines.train import TRAINERS
from momaviz.training.meta import TrainingMeta


def test_each_configuration_names_its_family_and_what_it_produces():
    assert family_of(ModelConfig(kind=ModelKind.MADNET)) is Family.INSTANCE
    assert family_of(ModelConfig(kind=ModelKind.MASKRCNN, category=Category.OBJECTS)) is Family.INSTANCE
    assert family_of(FCNConfig(Category.TASK_REGIONS, 64)) is Family.FCN
    assert Family.INSTANCE.produces is Produces.INSTANCES and Family.FCN.produces is Produces.MAPS


def test_every_family_has_a_trainer():
    assert set(TRAINERS) == set(Family)
    for trainer in TRAINERS.values():
        assert callable(trainer.run) and callable(trainer.recording) and callable(trainer.outcome)


def test_a_checkpoint_says_its_family(tmp_path):
    cfg = FCNConfig(Category.GRASP_TYPES, 64)
    ck = tmp_path / "fcn.pt"
    save_fcn(ck, ResNet34FCN(cfg.classes), cfg, TrainingMeta(model="resnet34_fcn"))
    family, loaded = checkpoint_family([ck])
    assert family is Family.FCN and loaded is not None and loaded["config"]["size"] == 64
    other = tmp_path / "other.pt"
    torch.save({"format": "momaviz-checkpoint"}, other)
    assert checkpoint_family([other]) == (Family.INSTANCE, None)  # read by ModelSource, which judges it
    assert checkpoint_family([ck, ck]) == (Family.INSTANCE, None)  # an FCN is one checkpoint alone
