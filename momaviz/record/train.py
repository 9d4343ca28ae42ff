"""The live training recording (``momaviz train --rrd`` / ``--connect``): loss terms and learning
rate per iteration, Val-S1 loss per epoch, and a few fixed Val-S1 images with the model's
detections drawn as ``eval --rrd`` draws them, every ``--watch-every`` iterations, on the
``iteration`` timeline (and ``epoch``).

Entity tree::

    /train/loss/<group>/<term>  Scalars per iteration: group ``shared`` (the sum ``loss`` and the
                                RPN's terms) or a head's category (its box, class and mask terms)
    /train/lr                   Scalars per iteration
    /val/loss                   Scalars at each epoch's end (Val-S1 loss)
    /watch_ap/<category>/<class|all>   box AP at IoU 0.5 over the watched images, per watch point
    /watch/<k>/image            the k-th watched image (static)
    /watch/<k>/<category>/gt|pred, /watch/<k>/fill/...   its layers per watch point (Frames)
    /watch_info                 every watched image's counts and AP per watch point (markdown)
    /watch/<k>/fill/maps/gt|pred    the FCN's recording: ground-truth maps (static), predicted maps
    /watch_miou/<category>/<#k|mean>    the FCN's: Eq. 3.5 mIoU of the watched images per watch point

Scalars go to rerun's time-series views (not the static plot ``Grid`` of the other recordings):
they grow as training runs and follow the timeline's cursor, which a static entity cannot."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..data.taxonomy import CATEGORIES, CLASSES, Category
from ..training.watch import FcnWatchPoint, WatchPoint, WatchSet
from . import fills
from .evaluation import EVAL_CODES, drawn_ground_truth, drawn_predictions
from .frames import IMAGE_DRAW_ORDER, Frames, read_image
from .layout import ImageGrid, image_bounds, image_view, make_layer
from .legend import legend_rows, legend_view, log_legend
from .maps import GT_MAPS, PRED_MAPS, maps_png
from .save import PANELS
from .style import FILL_ROOT, IMAGE, Code, class_color, fill_path, gt_path, log_contexts, pred_path

ITERATION = "iteration"
EPOCH = "epoch"
LOSS = "train/loss"
LR = "train/lr"
VAL_LOSS = "val/loss"
WATCH = "watch"
WATCH_AP = "watch_ap"
WATCH_INFO = "watch_info"
WATCH_MIOU = "watch_miou"
ALL_COLOR = (90, 90, 90)  # the "all" line: neutral, no class's colour (thicker)


def watch_prefix(k: int) -> str:
    """The entity prefix of the k-th watched image (``watch/2/``)."""
    return f"{WATCH}/{k}/"


SHARED = "shared"  # the loss terms of no one head: the sum and the RPN's
FALLING = rrb.PlotLegend(rrb.Corner2D.RightTop)  # a falling curve leaves the top right empty
RISING = rrb.PlotLegend(rrb.Corner2D.RightBottom)  # a rising one (AP from 0) the bottom right
AP_AXIS = rrb.ScalarAxis(range=(0.0, 1.05))  # an AP of 1.0 drawn below the frame, not on it


def loss_group(term: str) -> str:
    """The view a loss term is drawn in: its head's category (``objects_loss_mask``), else
    ``SHARED`` (``loss``, the sum; ``loss_objectness``; a one-head model's terms)."""
    return next((c.value for c in CATEGORIES if term.startswith(f"{c.value}_")), SHARED)


def _curves_tab(
    ap_views: Sequence[rrb.View], groups: Sequence[str] = (SHARED,), constant_lr: float | None = None
) -> rrb.Vertical:
    """The Curves tab: the loss terms (a view per ``groups``: the sum and the RPN's, then each
    head's: few enough lines for a legend that stays whole), learning rate and Val-S1 loss, then
    the watched images' scores. A ``constant_lr`` is drawn on a 0 .. 2 x lr axis (rerun's own range
    for a flat line is its value +- 1, where 1e-3 reads as 0) and named in the view's title."""
    lr_axis = None if constant_lr is None else rrb.ScalarAxis(range=(0.0, 2 * constant_lr))
    lr_name = "learning rate" if constant_lr is None else f"learning rate (constant {constant_lr:g})"
    losses = [
        rrb.TimeSeriesView(origin=f"/{LOSS}/{g}", plot_legend=FALLING,
                           name="loss: the sum and the RPN's terms" if g == SHARED else f"loss: the {g} head's terms")
        for g in groups
    ]  # fmt: skip
    return rrb.Vertical(
        rrb.Horizontal(*losses),
        rrb.Horizontal(
            rrb.TimeSeriesView(origin=f"/{LR}", name=lr_name, axis_y=lr_axis, plot_legend=FALLING),
            rrb.TimeSeriesView(origin=f"/{VAL_LOSS}", name="Val-S1 loss (per epoch)", plot_legend=FALLING),
        ),
        rrb.Horizontal(*ap_views),
        name="Curves",
    )


def fcn_training_blueprint(category: Category, sizes: Sequence[tuple[int, int]], lr: float) -> rrb.Blueprint:
    """The FCN's (Adam at the constant ``lr``): the Curves tab (with the watched images' mIoU), and a
    Maps tab: each watched image's ground-truth maps above its predicted maps (``sizes``: the watched
    images' (width, height), each view framed to its image), the scores and the class legend beside."""
    watched = len(sizes)
    miou = rrb.TimeSeriesView(origin=f"/{WATCH_MIOU}/{category.value}", name=f"{category.value}: mIoU (Eq. 3.5) of the watched images",
                              axis_y=AP_AXIS, plot_legend=RISING)  # fmt: skip
    views = []
    for layer, what in ((GT_MAPS, "ground-truth maps"), (PRED_MAPS, "predicted maps")):
        for k in range(watched):
            p = f"/{watch_prefix(k)}"
            views.append(image_view(f"#{k + 1} {what}", [f"{p}{IMAGE}", f"{p}{fill_path(layer)}", f"{p}fill"],
                                    image_bounds([sizes[k]]), origin=p.rstrip("/")))  # fmt: skip
    side = rrb.Vertical(rrb.TextDocumentView(origin=f"/{WATCH_INFO}", name="the watched images"),
                        legend_view(legend_rows(())), row_shares=[1, 2])  # fmt: skip
    maps = rrb.Horizontal(rrb.Grid(*views, grid_columns=watched), side, column_shares=[4, 1], name="Maps")
    return rrb.Blueprint(rrb.Tabs(_curves_tab([miou], constant_lr=lr), maps), *PANELS)


def training_blueprint(categories: Sequence[Category], sizes: Sequence[tuple[int, int]]) -> rrb.Blueprint:
    """Tabs: the curves (loss terms, learning rate, Val-S1 loss, the watched images' AP), then a tab
    per category: each watched image's ground truth (TP white / FN black) above its detections (TP
    white / FP magenta), each view framed to its image (``sizes``: the watched images' (width,
    height)), with the legend."""
    watched = len(sizes)
    curves = _curves_tab(
        [
            rrb.TimeSeriesView(
                origin=f"/{WATCH_AP}/{c.value}",
                name=f"{c.value}: box AP@0.5 of the watched images",
                axis_y=AP_AXIS,
                plot_legend=RISING,
            )
            for c in categories
        ],
        [SHARED, *(c.value for c in categories if len(categories) > 1)],
    )
    tabs = [curves]
    for c in categories:
        views = []
        for layer in (gt_path(c), pred_path(c)):
            for k in range(watched):
                p = f"/{watch_prefix(k)}"
                what = "ground truth" if layer == gt_path(c) else "detections"
                views.append(
                    image_view(f"#{k + 1} {what}", [f"{p}{IMAGE}", f"{p}{layer}/**", f"{p}fill/{layer}", f"{p}fill"],
                               image_bounds([sizes[k]]), origin=p.rstrip("/"))
                )  # fmt: skip
        side = rrb.Vertical(
            rrb.TextDocumentView(origin=f"/{WATCH_INFO}", name="the watched images"),
            legend_view(legend_rows(EVAL_CODES)),
            row_shares=[1, 2],
        )
        tabs.append(
            rrb.Horizontal(rrb.Grid(*views, grid_columns=watched), side, column_shares=[4, 1], name=c.value)
        )
    return rrb.Blueprint(rrb.Tabs(*tabs), *PANELS)


class TrainingRecording:
    """Logs a training run into ``rec`` as it goes (the caller owns the stream and its sinks)."""

    def __init__(
        self, rec: rr.RecordingStream, ws: WatchSet | None, codes: Sequence[Code] = EVAL_CODES
    ) -> None:
        """``codes``: the legend's codes (the instance models' TP / FP / FN; none for the FCN)."""
        self.rec, self.ws = rec, ws
        self.frames = [
            Frames(rec, timeline=ITERATION, prefix=watch_prefix(k))
            for k in range(len(ws.images) if ws else 0)
        ]
        log_contexts(rec)
        log_legend(rec, codes)
        for c in ws.categories if ws is not None else ():  # each class's line in its class colour
            for i, name in enumerate(CLASSES[c]):
                rec.log(
                    f"{WATCH_AP}/{c.value}/{name}",
                    rr.SeriesLines(colors=[class_color(c, i)], names=[name]),
                    static=True,
                )
            rec.log(f"{WATCH_AP}/{c.value}/all", rr.SeriesLines(colors=[ALL_COLOR], names=["all"], widths=[2.0]),
                    static=True)  # fmt: skip
        for k, img in enumerate(ws.images if ws is not None else ()):
            raw = read_image(ws.data, img)  # type: ignore[union-attr]
            media = "image/png" if raw[:4] == b"\x89PNG" else "image/jpeg"
            image = rr.EncodedImage(contents=raw, media_type=media, draw_order=IMAGE_DRAW_ORDER)
            rec.log(f"{watch_prefix(k)}{IMAGE}", image, static=True)

    def _at(self, iteration: int, epoch: int) -> None:
        self.rec.set_time(ITERATION, sequence=iteration)
        self.rec.set_time(EPOCH, sequence=epoch)

    def step(self, iteration: int, epoch: int, losses: dict[str, float], lr: float) -> None:
        """One optimizer step's loss terms and learning rate."""
        self._at(iteration, epoch)
        for k, v in losses.items():
            self.rec.log(f"{LOSS}/{loss_group(k)}/{k}", rr.Scalars(v))
        self.rec.log(LR, rr.Scalars(lr))

    def epoch_end(self, iteration: int, epoch: int, val_loss: float | None) -> None:
        """An epoch's end (``epoch`` 1-based: the epochs done); its Val-S1 loss where there is one."""
        self._at(iteration, epoch)
        if val_loss is not None:
            self.rec.log(VAL_LOSS, rr.Scalars(val_loss))

    def watch(self, point: WatchPoint, epoch: int) -> None:
        """The watched images at ``point``: each category's ground truth and detections, coded by
        the matches at the operating point, the image's counts and AP; and the AP curves."""
        assert self.ws is not None
        self._at(point.iteration, epoch)
        for c in self.ws.categories:
            names = CLASSES[c]
            for i, name in enumerate(names):
                v = point.class_ap[c][i]
                if v is not None:
                    self.rec.log(f"{WATCH_AP}/{c.value}/{name}", rr.Scalars(v))
            if point.all_ap[c] is not None:
                self.rec.log(f"{WATCH_AP}/{c.value}/all", rr.Scalars(point.all_ap[c]))
        cats = self.ws.categories
        lines = [
            f"At iteration **{point.iteration}**: TP/FP/FN by masks at score >= 0.5, box AP at IoU 0.5",
            "",
            "| # | image | " + " | ".join(c.value for c in cats) + " |",
            "|---|---|" + "---|" * len(cats),
        ]  # a row an image: short enough to stay whole in its panel
        for k, (img, frames) in enumerate(zip(self.ws.images, self.frames, strict=True)):
            frames.fill_scale(point.iteration, fills.scale_for(img.width, img.height))
            cells = []
            for c in cats:
                m = point.matches[(img.id, c)]
                tp, fp, fn = m.errors("segm")
                ap = point.image_ap[(img.id, c)]
                cells.append(f"{tp}/{fp}/{fn} {'-' if ap is None else f'{ap:.2f}'}")
            lines.append(f"| #{k + 1} | `{img.file_name}` | " + " | ".join(cells) + " |")
            for c in cats:
                m = point.matches[(img.id, c)]
                for path, drawn in (
                    (gt_path(c), drawn_ground_truth(img, c, m)),
                    (pred_path(c), drawn_predictions(img, c, m)),
                ):
                    layer = make_layer(
                        path, c, img.width, img.height, drawn, scale=WATCH_GRID.scale(img.width, img.height)
                    )
                    frames.layer(point.iteration, layer, fills.render(layer.fill))
            frames.next_frame()
            frames.flush()  # live: the viewer gets each point as it is made
        self.rec.log(WATCH_INFO, rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN))


WATCH_GRID = ImageGrid(views=2 * 4, columns=4, shares=(4, 1))
"""How the category tabs lay out (two rows of the default four watched images)."""


class FcnTrainingRecording(TrainingRecording):
    """The ResNet-34 FCN's run: the same curves, and per watch point each watched image's predicted
    maps beside its ground-truth maps (logged once, statically), drawn as ``eval``'s semantic
    recording draws them (``semantic.maps_png``), with the mIoU (Eq. 3.5) of each and their mean."""

    def __init__(
        self, rec: rr.RecordingStream, ws: WatchSet, category: Category, gt: Sequence[np.ndarray]
    ) -> None:
        super().__init__(rec, ws, codes=())
        self.category = category
        for k, (img, g) in enumerate(zip(ws.images, gt, strict=True)):
            p = watch_prefix(k)
            s = fills.scale_for(img.width, img.height)
            rec.log(f"{p}{FILL_ROOT}", rr.Transform3D(scale=(1 / s, 1 / s, 1.0)), static=True)
            rec.log(f"{p}{fill_path(GT_MAPS)}", rr.EncodedImage(contents=maps_png(category, g), media_type="image/png"),
                    static=True)  # fmt: skip

    def watch_maps(self, point: FcnWatchPoint, epoch: int) -> None:
        assert self.ws is not None
        self._at(point.iteration, epoch)
        c = self.category
        self.rec.log(f"{WATCH_MIOU}/{c.value}/mean", rr.Scalars(point.mean_eq35))
        lines = [f"At iteration **{point.iteration}** (mIoU: Eq. 3.5 over the classes present)", ""]
        for k, (img, m, sc) in enumerate(zip(self.ws.images, point.maps, point.scores, strict=True)):
            self.rec.log(f"{WATCH_MIOU}/{c.value}/#{k + 1}", rr.Scalars(sc["eq35"]))
            png = rr.EncodedImage(contents=maps_png(c, m), media_type="image/png")
            self.rec.log(f"{watch_prefix(k)}{fill_path(PRED_MAPS)}", png)
            lines.append(
                f"- **#{k + 1}** `{img.file_name}`: mIoU {sc['eq35']:.3f}, pixel accuracy {sc['pixel_accuracy']:.3f}"
            )
        self.rec.log(WATCH_INFO, rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN))
