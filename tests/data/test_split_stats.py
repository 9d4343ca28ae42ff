"""A split's statistics (the manifest's and check's): counts per class, the twin share, the sizes."""

import json

import msgspec
import numpy as np

from momaviz.data.dataset import MANIFEST, ImageRecord, Instance, load_split
from momaviz.data.split_stats import SizeStats, SplitStatistics, instance_sizes, split_statistics
from momaviz.data.taxonomy import CATEGORIES, CLASSES, Category, Split


def test_instance_sizes_by_hand():
    sq = lambda s: np.array([[0, 0], [s, 0], [s, s], [0, s]], float)  # noqa: E731
    rec = ImageRecord(
        id=1, file_name="a.jpg", width=100, height=100,
        instances={Category.OBJECTS: [Instance(0, (sq(5),)), Instance(0, (sq(10),)), Instance(1, (sq(40),)),
                                      Instance(1, (sq(50),), iscrowd=True)]},
    )  # fmt: skip
    sz = instance_sizes([rec])
    o = sz["objects"]
    assert o.instances == 3 and o.median_px2 == 100.0  # 25, 100, 1600 (the crowd region left out)
    assert o.share_under_64_px2 == round(1 / 3, 4) and o.share_under_256_px2 == round(2 / 3, 4)
    assert o.share_under_1024_px2 == round(2 / 3, 4)
    assert o.median_px2_per_class == {"bottle": 62.5, "cup": 1600.0}
    assert sz["grasp_types"] == SizeStats(0)


def test_the_manifest_holds_the_statistics_of_the_split_it_describes(tiny_root):
    man = json.loads((tiny_root / MANIFEST).read_text())
    data = load_split(tiny_root, Split.VAL_S1)
    stats = split_statistics(data.images)
    assert msgspec.convert(man["splits"]["val-s1"], SplitStatistics) == stats
    assert list(man["splits"]["val-s1"]) == ["images", *(c.value for c in CATEGORIES), "twins", "sizes"]
    for c in CATEGORIES:  # counted by hand from the records
        assert list(stats.per_class(c)) == list(CLASSES[c])
        assert sum(stats.per_class(c).values()) == sum(len(r.of(c)) for r in data.images)
    assert stats.images == len(data.images)


def test_an_empty_split_has_zero_counts_and_no_sizes():
    stats = split_statistics([])
    assert stats.images == 0 and stats.twins.share is None
    assert all(sz == SizeStats(0) for sz in stats.sizes.values())
    assert msgspec.to_builtins(stats)["sizes"]["objects"] == {"instances": 0}
