from rerun.chunk import RrdReader

from momaviz.pipelines.demo import DemoConfig, run_demo
from momaviz.scoring.results import load_results_file

from ..conftest import info_texts


def test_shrunken_demo_end_to_end(tmp_path):
    cfg = DemoConfig(
        out=tmp_path / "demo-out",
        results_dir=tmp_path / "results",
        recording=tmp_path / "demo.rrd",
        tables=tmp_path / "tables.md",
        baselines=True,
        synth_scale=0.25,
        max_iters=2,
        rrd_limit=2,
        model=dict(backbone="mobilenet_v3_large", min_size=64, max_size=128),
        train=dict(batch_size=2, lr=0.01, epochs=5, workers=0),
    )
    from momaviz.progress import silent

    stages = []
    r = run_demo(cfg, lambda name, total: (stages.append(name), silent(name, total))[1])
    assert stages[0] == "synth" and "train madnet" in stages and "recording" in stages
    assert (cfg.out / "data" / "dataset.json").is_file()
    assert len(r.checkpoints) == 4  # MAD-Net + three Mask R-CNNs
    names = set()
    for p in r.result_files:
        doc = load_results_file(p)
        names.add(doc.model.name)
        assert doc.model.training_info().iterations == 2
    assert names == {"MAD-Net (demo)", "Mask R-CNN (demo)"}
    md = cfg.tables.read_text()
    assert (
        "| MAD-Net (demo) | Val-S1 |" in md
        and "| Mask R-CNN (demo) | Test-I |" in md
        and "MAD-Net (thesis)" in md
    )
    assert "† MAD-Net trains all three categories in one run" in md
    summary = RrdReader(cfg.recording).store().summary()
    assert (
        "/objects/pred/boxes" in summary and "/fill/objects/pred" in summary and "/pr/segm rows=1" in summary
    )
    assert len(RrdReader(cfg.recording).blueprints()) == 1
    assert r.seconds["total"] > 0
    assert all(p.exists() for p in (r.dataset, r.recording, r.tables, *r.checkpoints, *r.result_files))
    # MAD-Net's training is recorded too, beside the evaluation recording, as train --rrd records it
    assert r.train_recording == tmp_path / "demo-train.rrd"
    trained = RrdReader(r.train_recording).store().summary()
    assert "/train/loss/shared/loss" in trained and "/watch/0/image" in trained and "/watch_info" in trained
    # the viewer opens on the last frame: the demo puts Val-S1's showcase image there (the rule's
    # pick from the model's own matches, said in the panel), then the split in file order
    texts = info_texts(cfg.recording)
    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import Split
    from momaviz.scoring.matching import match_splits, showcase

    data = load_split(cfg.out / "data", Split.VAL_S1)
    (sm,) = match_splits([data], r.predictions, 0.5, None)
    best = next(i for i in data.images if i.id == showcase(sm))
    opening = texts[max(texts)]
    assert opening.startswith("**Opens here:** the image of the split where the model matches most")
    assert "**Val-S1**" in opening and f"`{best.file_name}`" in opening
    assert "Opens here" not in texts[max(texts) - 1]
    from momaviz.report.text import demo_text

    text = demo_text(r)
    assert text.startswith(f"recording:   {cfg.recording}")  # where it went, first
    assert f"\ntraining:    {r.train_recording}  " in text
    assert "box AP, all classes" in text and text.count("  thesis MAD-Net") == 3 and "\nnext:" in text
