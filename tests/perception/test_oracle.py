import time

import numpy as np
import pytest

from dronevla_cli.perception.oracle import OracleDetector, describe, query_matches, visible_extents
from dronevla_cli.types import CameraIntrinsics, Frame, ObjectInfo

RED_CUP = ObjectInfo("red_cup", "cup", "red")
BLUE_CUP = ObjectInfo("blue_cup", "cup", "blue")
BOTTLE = ObjectInfo("water_bottle", "water bottle", "blue", synonyms=("flask",))
SCREWDRIVER = ObjectInfo("red_screwdriver", "screwdriver", "red")
ORANGE = ObjectInfo("orange_1", "orange")
OBJECTS = (RED_CUP, BLUE_CUP, BOTTLE, SCREWDRIVER)


@pytest.mark.parametrize(
    ("query", "info", "expected"),
    [
        ("red cup", RED_CUP, True),
        ("the red cup", RED_CUP, True),
        ("Red Cups", RED_CUP, True),
        ("cup", RED_CUP, True),
        ("cup", BLUE_CUP, True),
        ("a cup", BLUE_CUP, True),
        ("green cup", RED_CUP, False),
        ("blue cup", RED_CUP, False),
        ("mug", RED_CUP, False),
        ("red_cup", RED_CUP, True),
        ("red screwdriver", RED_CUP, False),
        ("red screwdriver", SCREWDRIVER, True),
        ("water bottle", BOTTLE, True),
        ("bottle", BOTTLE, False),  # category is "water bottle"
        ("the blue flask", BOTTLE, True),
        ("red flask", BOTTLE, False),
        ("water_bottle", BOTTLE, True),
        ("orange", ORANGE, True),  # a colour word that is the category itself
        ("grey cup", ObjectInfo("gray_cup", "cup", "gray"), True),
        ("", RED_CUP, False),
        ("the", RED_CUP, False),
    ],
)
def test_query_matching_table(query, info, expected):
    assert query_matches(query, info) is expected


def test_synonym_matches():
    mug_cup = ObjectInfo("red_cup", "cup", "red", synonyms=("mug",))
    assert query_matches("red mug", mug_cup)
    assert query_matches("mugs", mug_cup)


def test_describe():
    assert describe(RED_CUP) == "red cup"
    assert describe(ORANGE) == "orange"
    assert describe(ObjectInfo("tb", "tennis_ball", "yellow")) == "yellow tennis ball"


K = CameraIntrinsics(320, 240, 250.0, 250.0, 160.0, 120.0)


def scene():
    """Red cup at cols 40..79 rows 100..159, its right part hidden by the blue cup (cols 70..109)."""
    seg = np.full((240, 320), -1, np.int32)
    seg[100:160, 40:80] = 0
    seg[90:170, 70:110] = 1
    seg[20:60, 200:230] = 2
    seg[200:202, 10:12] = 3  # 4 pixels: too small to detect
    return Frame(
        0.0,
        np.zeros((240, 320, 3), np.uint8),
        np.full((240, 320), 2.0, np.float32),
        K,
        np.eye(4),
        segmentation=seg,
        objects=OBJECTS,
    )


def exact_detector(**kw):
    args = {"box_noise_px": 0.0, "miss_rate": 0.0, "false_positive_rate": 0.0} | kw
    return OracleDetector(np.random.default_rng(0), **args)


def test_visible_extents_vectorised():
    counts, boxes = visible_extents(scene().segmentation, 4)
    assert counts.tolist() == [60 * 30, 80 * 40, 40 * 30, 4]
    assert boxes[0].tolist() == [40, 100, 69, 159]  # visible part only
    assert boxes[1].tolist() == [70, 90, 109, 169]
    assert boxes[2].tolist() == [200, 20, 229, 59]


def test_boxes_match_visible_pixel_extent():
    dets = exact_detector().detect(scene(), ["red cup"])
    assert len(dets) == 1
    d = dets[0]
    assert d.box_xyxy == (40.0, 100.0, 69.0, 159.0)
    assert d.label == "red_cup" and d.query == "red cup"
    assert 0.6 <= d.score <= 0.95


def test_category_query_returns_every_instance_and_small_objects_are_skipped():
    dets = exact_detector().detect(scene(), ["cup"])
    assert sorted(d.label for d in dets) == ["blue_cup", "red_cup"]
    assert exact_detector().detect(scene(), ["red screwdriver"]) == []
    assert exact_detector(min_pixels=3).detect(scene(), ["red screwdriver"])[0].label == "red_screwdriver"


def test_empty_queries_list_everything_visible():
    dets = exact_detector().detect(scene(), [])
    assert sorted((d.label, d.query) for d in dets) == [
        ("blue_cup", "blue cup"),
        ("red_cup", "red cup"),
        ("water_bottle", "blue water bottle"),
    ]


def test_box_noise_is_small_and_inside_image():
    det = OracleDetector(np.random.default_rng(1), box_noise_px=1.5, miss_rate=0.0, false_positive_rate=0.0)
    offsets = []
    for _ in range(200):
        (d,) = det.detect(scene(), ["red cup"])
        x0, y0, x1, y1 = d.box_xyxy
        assert 0 <= x0 <= x1 <= 319 and 0 <= y0 <= y1 <= 239
        offsets.append(np.subtract(d.box_xyxy, (40, 100, 69, 159)))
    offsets = np.array(offsets)
    assert np.abs(offsets.mean(axis=0)).max() < 0.4
    assert offsets.std(axis=0) == pytest.approx([1.5] * 4, rel=0.2)


def test_miss_rate_statistics():
    det = OracleDetector(np.random.default_rng(2), miss_rate=0.2, false_positive_rate=0.0)
    n, frame = 2000, scene()
    hits = sum(len(det.detect(frame, ["red cup"])) for _ in range(n))
    # Binomial(2000, 0.8): sd ~ 18; allow 4 sd.
    assert abs(hits - 0.8 * n) < 4 * np.sqrt(n * 0.2 * 0.8)


def test_false_positives_rate_label_and_score():
    det = OracleDetector(np.random.default_rng(3), miss_rate=0.0, false_positive_rate=0.3)
    n, frame = 1000, scene()
    fps = []
    for _ in range(n):
        for d in det.detect(frame, ["red cup"]):
            if d.label != "red_cup":
                fps.append(d)
    assert abs(len(fps) - 0.3 * n) < 4 * np.sqrt(n * 0.3 * 0.7)
    assert all(d.query == "red cup" for d in fps)
    assert all(d.label in ("blue_cup", "water_bottle") for d in fps)
    assert all(d.score < 0.6 for d in fps)


def test_false_positive_on_clutter_when_nothing_else_is_visible():
    frame = scene()
    seg = np.where(frame.segmentation == 0, 0, -1).astype(np.int32)
    frame = Frame(0.0, frame.rgb, frame.depth_m, K, np.eye(4), segmentation=seg, objects=OBJECTS)
    det = OracleDetector(np.random.default_rng(4), miss_rate=0.0, false_positive_rate=1.0)
    dets = det.detect(frame, ["red cup"])
    assert [d.label for d in dets] == ["red_cup", "background"]  # best score first
    x0, y0, x1, y1 = dets[1].box_xyxy
    assert 0 <= x0 < x1 <= 319 and 0 <= y0 < y1 <= 239


def test_seeded_runs_repeat():
    a = [OracleDetector(np.random.default_rng(9), miss_rate=0.3).detect(scene(), ["cup"]) for _ in range(2)]
    assert [d.box_xyxy for d in a[0]] == [d.box_xyxy for d in a[1]]


def test_needs_segmentation():
    frame = Frame(0.0, np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.float32), K, np.eye(4))
    with pytest.raises(ValueError, match="segmentation"):
        exact_detector().detect(frame, ["cup"])


def test_per_frame_cost():
    frame = scene()
    det = OracleDetector(np.random.default_rng(5))
    det.detect(frame, ["red cup"])
    n = 200
    t0 = time.perf_counter()
    for _ in range(n):
        det.detect(frame, ["red cup"])
    dt_ms = (time.perf_counter() - t0) / n * 1e3
    # Target < 1 ms on a 320x240 frame; the bound is loose so a loaded CI machine does not flake.
    assert dt_ms < 5.0
