"""A training recording of the demo's shape, in seconds, for ``bench_rrd_open.py``: 489 iterations,
the watched images (4 of Val-S1) drawn every 50 and at the last, an epoch every 40, a MAD-Net's 13
loss terms and a cosine learning rate, logged through ``record.train.TrainingRecording`` as a run
logs them. A checkpoint draws the watch points (once: the same detections at each); the loss values
are made up (a decay and noise, seeded). Writes OUT as a run leaves it before its end, and
OUT's name with ``-compact`` as the run leaves it (``pipelines.train.compact_recording``).

usage: python scripts/make_train_rrd.py DATA CHECKPOINT OUT.rrd
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import torch

from momaviz.data.taxonomy import CATEGORIES
from momaviz.models.checkpoint import load_checkpoint
from momaviz.pipelines.train import compact_recording
from momaviz.record.save import Destination, new_recording, save
from momaviz.record.train import TrainingRecording, training_blueprint
from momaviz.training.watch import watch_point, watch_set

ITERS, WATCH_EVERY, EPOCH = 489, 50, 40


def main() -> None:
    root, ck, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    c = load_checkpoint(ck)
    model = c.model()
    ws = watch_set(root, 4, tuple(CATEGORIES))
    bp = training_blueprint(CATEGORIES, [(i.width, i.height) for i in ws.images])
    heads = [f"{x.value}_loss_{t}" for x in CATEGORIES for t in ("classifier", "box_reg", "mask")]
    terms = ["loss", "loss_objectness", "loss_rpn_box_reg", *heads]
    rng = np.random.default_rng(0)
    point = watch_point(model, c.config, ws, WATCH_EVERY, torch.device("cpu"))

    def fill(rec, _frames) -> None:  # noqa: ANN001
        tr = TrainingRecording(rec, ws)
        for it in range(1, ITERS + 1):
            ep = it // EPOCH
            losses = {t: float(3 * math.exp(-it / 200) + 0.1 * rng.random()) for t in terms}
            tr.step(it, ep, losses, 3e-3 * 0.5 * (1 + math.cos(math.pi * it / ITERS)))
            if it % WATCH_EVERY == 0 or it == ITERS:
                tr.watch(dataclasses.replace(point, iteration=it), ep)
            if it % EPOCH == 0:
                tr.epoch_end(it, ep, float(2 * math.exp(-it / 300)))

    save(Destination.of(out), new_recording("training", "bench"), bp, fill)
    compact = out.with_name(out.stem + "-compact.rrd")
    shutil.copyfile(out, compact)
    compact_recording(compact)
    print(f"{out}: {out.stat().st_size / 1e6:.1f} MB; {compact}: {compact.stat().st_size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
