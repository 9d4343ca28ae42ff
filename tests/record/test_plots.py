"""record.plots: a grid's layout at its fitted zoom keeps labels clear of each other (labels keep
their screen size, so their extent in scene units is their pixel width times the zoom)."""

import pytest

from momaviz.record.legend import LEGEND_SWATCH_HALF, legend_entries
from momaviz.record.plots import (
    CELL,
    KEY_GAP,
    KEY_STROKE,
    KEY_TEXT_GAP,
    PLOT,
    VIEW_PX,
    Cell,
    Grid,
    pr_y_ticks,
)


def _keyed(rows: int, cols: int, n_key: int, legend) -> Grid:
    cells = tuple(
        Cell(r, k, "t", key=[("0.500", (1, 2, 3))] * n_key, y_ticks=pr_y_ticks(k))
        for r in range(rows)
        for k in range(cols)
    )
    return Grid("p", cells, tuple(legend))


@pytest.mark.parametrize(
    "grid",
    [
        _keyed(3, 4, 7, legend_entries(())),  # eval's PR curves: 3 categories x 4 splits
        _keyed(4, 7, 2, [("oracle-a", (1, 2, 3)), ("oracle-b", (4, 5, 6))]),  # compare, grasp types
        _keyed(1, 2, 3, [("maskrcnn_r50_fpn_1x_coco, epoch 12", (1, 2, 3))]),  # a long model name
    ],
)
def test_a_fitted_grid_keeps_its_labels_apart(grid):
    f = grid.fit
    # the zoom is the one at which the grid and its legend fill the view (the fit converged)
    x1 = grid.legend_x + (f.swatch_x + 10) * f.scale
    h = max(grid.rows * CELL, len(grid.legend) * 10 * f.scale) + 28
    assert f.units_per_px == pytest.approx(max((x1 + 45) / VIEW_PX[0], h / VIEW_PX[1]), rel=0.02)
    # a key's text ends before the next cell's widest y tick label begins
    key_end = PLOT + KEY_GAP + KEY_STROKE + KEY_TEXT_GAP + 2 * f.half("0.500")
    next_tick = f.pitch - 4 - 2 * max(f.half(t) for t in pr_y_ticks(1))
    assert key_end < next_tick
    # the legend's swatches clear its longest name
    longest = max((n for n, _ in grid.legend), key=len)
    assert f.swatch_x * f.scale - LEGEND_SWATCH_HALF * f.scale > f.half(longest)
    # legend rows and key rows are at least a label's height apart on screen
    assert 10 * f.scale / f.units_per_px >= 18
    n = max(len(c.key) for c in grid.cells)
    assert min(24 * f.units_per_px, PLOT / n) / f.units_per_px >= 18


def test_a_grid_without_keys_keeps_the_plain_pitch():
    cells = tuple(Cell(r, k, "t", bars=[("1", (1, 2, 3), 0.5)]) for r in range(3) for k in range(5))
    assert Grid("c", cells, tuple(legend_entries(()))).fit.pitch == CELL


def test_a_tiny_positive_bar_still_draws_a_stub_and_zero_none():
    """An AP of 0.004 is a visible stub before its number (it drew nothing); an AP of 0 no bar."""
    from momaviz.record.plots import _data_marks, _Marks

    bars = [
        ("0.004 (n 3)", (1, 2, 3), 0.004),
        ("0.000 (n 2)", (1, 2, 3), 0.0),
        ("0.500 (n 9)", (1, 2, 3), 0.5),
    ]
    cell = Cell(0, 0, "t", bars=bars, row_names=("a", "b", "c"))
    grid = Grid("p", (cell,))
    m = _Marks()
    _data_marks(m, grid, cell, 0.0, 0.0)
    assert len(m.boxes) == 2  # the stub and the half bar; nothing for 0
    stub, half = sorted(m.boxes, key=lambda b: b[2])
    r = stub[0]  # a bar box starts its outline radius in, and ends as much short of its end
    assert 0 < stub[2] < 0.05 * PLOT and abs(half[0] + half[2] + r - 0.5 * PLOT) < 1e-6
    assert [t for t in m.labels if "(n" in t] == [t for t, _, _ in bars]  # every number said
