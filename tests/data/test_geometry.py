import numpy as np
import pytest

from momaviz.data.geometry import (
    mask_to_polygons,
    polygon_area,
    polygons_bbox_xywh,
    polygons_to_rle,
    rasterize,
)

SQUARE = np.array([[2.0, 3.0], [12.0, 3.0], [12.0, 9.0], [2.0, 9.0]])


def test_polygon_area_and_box_of_a_rectangle():
    assert polygon_area(SQUARE) == pytest.approx(60.0)
    assert polygons_bbox_xywh([SQUARE]) == pytest.approx((2.0, 3.0, 10.0, 6.0))


def test_rasterize_fills_the_polygon_boundary_pixels_included():
    m = rasterize([SQUARE], 20, 20)
    assert m.dtype == np.uint8 and int(m.sum()) == 11 * 7  # columns 2..12, rows 3..9
    assert m[3:10, 2:13].all()


def test_rle_and_raster_agree():
    from pycocotools import mask as mask_utils

    rle = polygons_to_rle([SQUARE], 20, 20)
    assert rle["size"] == [20, 20]
    # pycocotools rasterizes the area (60 px), cv2 the closed boundary (77 px): they differ by the rim
    assert 0 < np.abs(mask_utils.decode(rle).astype(int) - rasterize([SQUARE], 20, 20)).sum() <= 17


def test_a_mask_traces_back_to_a_polygon_of_its_area():
    m = np.zeros((20, 20), np.uint8)
    m[4:10, 5:15] = 1
    polys = mask_to_polygons(m, epsilon=0.0, min_area=0.0)
    assert len(polys) == 1 and polygon_area(polys[0]) == pytest.approx(60, abs=20)
