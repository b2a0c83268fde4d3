"""The realism profiles' perception errors (issue 17): each model's statistics, association by position,
latency, the old noise keys' error, and the ideal world unchanged."""

# ruff: noqa: N803, N806 - transforms keep their conventional names (T_world_cam)
import math

import numpy as np
import pytest

from dronevla_cli.config import ConfigError, DetectionRealism, PoseRealism, load_platform
from dronevla_cli.config.realism_perception import DepthRealism, StereoDepth
from dronevla_cli.mission.world_model import WorldModel
from dronevla_cli.perception.delayed import delayed
from dronevla_cli.perception.human import SimPoseEstimator, torso_center
from dronevla_cli.perception.localize import project
from dronevla_cli.perception.oracle import OracleDetector, occluded_fraction
from dronevla_cli.sim.depth_model import dark_holes, stereo_shadow, stereo_shadow_reference
from dronevla_cli.types import CameraIntrinsics, Detection, Frame, ObjectInfo

K = CameraIntrinsics(320, 240, 216.0, 216.0, 159.5, 119.5)
PAPER = load_platform()[0].realism.get("paper")


# --- config -----------------------------------------------------------------------------------------


def test_paper_depth_is_the_d435_formula_within_its_datasheet_band():
    # Intel: RMS = z^2 * subpixel / (focal_px * baseline) = 4 * 0.08 / (424 * 0.05) = 15.1 mm at 2 m;
    # the D435 datasheet promises <= 2 % (40 mm) at 2 m.
    assert PAPER.depth.sigma_m(2.0) == pytest.approx(0.0151, abs=2e-4)
    assert PAPER.depth.sigma_m(2.0) <= 0.02 * 2.0
    with pytest.raises(ValueError, match="once"):
        DepthRealism(quadratic_per_m=0.004, stereo=StereoDepth())


@pytest.mark.parametrize(
    ("section", "line", "moved_to"),
    [
        ("camera", "  depth_noise: {base_m: 0.002, quadratic_per_m: 0.004}", "depth"),
        ("perception", "  detector: {type: oracle, miss_rate: 0.1}", r"detection\.miss_rate"),
        ("perception", "  pose_estimator: {type: sim, noise_px: 2.0}", r"pose\.noise_px"),
    ],
)
def test_an_old_noise_key_says_where_it_moved(tmp_path, section, line, moved_to):
    path = tmp_path / "platform.yaml"
    path.write_text(f"{section}:\n{line}\n")
    with pytest.raises(
        ConfigError,
        match=rf"has moved into the realism profiles: set it as realism\.profiles\.<name>\.{moved_to}",
    ):
        load_platform(path)


# --- depth --------------------------------------------------------------------------------------------


def test_stereo_shadow_is_the_disparity_step_left_of_a_near_edge():
    z = np.full((10, 100), 2.0, np.float32)
    z[:, 50:70] = 1.0  # a near object; the right imager sits 5 cm to the right
    hidden = stereo_shadow(z, fx_px=216.0, baseline_m=0.05)
    width_px = 216.0 * 0.05 * (1 / 1.0 - 1 / 2.0)  # 5.4 px
    cols = np.flatnonzero(hidden[5])
    assert cols.max() == 49 and len(cols) == math.floor(width_px)  # left of the edge only
    assert not hidden[:, 70:].any()


def test_stereo_shadow_is_its_shift_by_shift_definition_pixel_for_pixel():
    # The sliding maximum against one shift at a time: noisy steps, holes, narrow images, every band width,
    # and edges whose disparity step lands exactly on a whole pixel (float32 rounding decides there).
    rng = np.random.default_rng(0)
    for _ in range(60):
        h, w = int(rng.integers(1, 20)), int(rng.integers(1, 60))
        z = rng.choice([0.0, 0.1, 0.21, 0.3, 0.5, 1.0, 2.0, 5.0], size=(h, w)).astype(np.float32)
        z = np.maximum(z + rng.normal(0, 0.03, z.shape).astype(np.float32) * (rng.random(z.shape) < 0.5), 0)
        max_px = int(rng.integers(1, 30))
        fast, plain = stereo_shadow(z, 216.0, 0.05, max_px), stereo_shadow_reference(z, 216.0, 0.05, max_px)
        assert np.array_equal(fast, plain)
    z = np.full((1, 60), 2.0, np.float32)
    z[0, 30:] = 1.0
    for fx in np.linspace(100.0, 400.0, 121):  # band widths 2.5 to 10 px, some exactly whole
        assert np.array_equal(stereo_shadow(z, fx, 0.05), stereo_shadow_reference(z, fx, 0.05))
    # A sliding maximum that looked one column too far would widen every band: caught.
    assert stereo_shadow(z, 216.0, 0.05).sum() == 5


def test_joint_depths_are_the_window_medians_of_one_window_at_a_time():
    from dronevla_cli.perception.human import _depth_at_pixels_reference, depth_at_pixels

    rng = np.random.default_rng(1)
    for _ in range(100):
        h, w = int(rng.integers(3, 30)), int(rng.integers(3, 30))
        d = (np.round(rng.uniform(0.1, 5.0, (h, w)) * 1000) * 0.001).astype(np.float32)
        d[rng.random((h, w)) < rng.choice([0.0, 0.3, 0.9, 1.0])] = 0.0
        d[0, 0], d[-1, -1] = np.nan, np.inf
        uv = rng.uniform(-3, max(h, w) + 3, (int(rng.integers(0, 30)), 2))
        half = rng.random(len(uv)) < 0.2
        uv[half] = np.floor(uv[half]) + 0.5  # ties: rounded half to even, as round() does
        uv[rng.random(len(uv)) < 0.1, 0] = np.nan
        r = int(rng.integers(0, 4))
        assert np.array_equal(depth_at_pixels(d, uv, r), _depth_at_pixels_reference(d, uv, r), equal_nan=True)


def test_dark_surfaces_lose_depth_at_their_rate():
    rgb = np.full((200, 200, 3), 200, np.uint8)
    rgb[:, :100] = 10  # near-black half
    holes = dark_holes(rgb, 20.0, 0.5, np.random.default_rng(0))
    assert holes[:, :100].mean() == pytest.approx(0.5, abs=0.02) and not holes[:, 100:].any()


# --- detection ----------------------------------------------------------------------------------------

RED_CUP = ObjectInfo("red_cup", "cup", "red")
RED_APPLE = ObjectInfo("apple", "apple", "red")
BLUE_CUP = ObjectInfo("blue_cup", "cup", "blue")
BOOK = ObjectInfo("book", "book", "brown")


def scene(t=0.0, small_side_px=40):
    seg = np.full((240, 320), -1, np.int32)
    seg[100:140, 20:60] = 0  # red cup, 40 px
    seg[100:140, 100:140] = 1  # red apple (same colour)
    seg[100:140, 180:220] = 2  # blue cup (same category)
    seg[20 : 20 + small_side_px, 260 : 260 + small_side_px] = 3  # the book, small_side_px square
    depth = np.full((240, 320), 2.0, np.float32)
    return Frame(t, np.zeros((240, 320, 3), np.uint8), depth, K, np.eye(4), segmentation=seg,
                 objects=(RED_CUP, RED_APPLE, BLUE_CUP, BOOK))  # fmt: skip


def test_boxes_are_named_by_description_never_by_instance():
    det = OracleDetector.from_realism(DetectionRealism(labels="description", miss_rate=0.0), seed=1)
    inventory = det.detect(scene(), [])
    assert sorted(d.label for d in inventory) == ["blue cup", "brown book", "red apple", "red cup"]
    assert {d.label for d in det.detect(scene(), ["red cup"])} == {"red cup"}


def test_ideal_detection_is_the_old_oracle():
    old = OracleDetector(
        seed=5
    )  # the defaults the platform YAML had: 1.5 px, 5 % misses, 2 % false positives
    new = OracleDetector.from_realism(DetectionRealism(), seed=5)
    for t in np.arange(0.0, 3.0, 1 / 15):
        assert new.detect(scene(t), ["red cup"]) == old.detect(scene(t), ["red cup"])
        assert new.detect(scene(t), []) == old.detect(scene(t), [])


def _found_share(realism, frame_of, n=250, query=None):
    det = OracleDetector.from_realism(realism, seed=2)
    hits = [any(d.label == "book" for d in det.detect(frame_of(k / 15), [] if query is None else [query]))
            for k in range(n)]  # fmt: skip
    return float(np.mean(hits))


def test_small_boxes_are_missed_as_the_size_model_says():
    r = DetectionRealism(miss_rate=0.0, small_box_px=8.0)
    for side in (6, 12):
        expected = 1.0 - math.exp(-(side * side) / 64.0)  # 0.43 and 0.89
        assert _found_share(r, lambda t, s=side: scene(t, s)) == pytest.approx(expected, abs=0.07)


def test_occluded_objects_are_missed_more():
    frame = scene()
    depth = frame.depth_m.copy()
    depth[20:60, 280:320] = 1.0  # the book's right half hidden behind something nearer
    seg = frame.segmentation.copy()
    seg[20:60, 280:320] = -1
    hidden = Frame(0.0, frame.rgb, depth, K, np.eye(4), segmentation=seg, objects=frame.objects)
    share = occluded_fraction(seg, depth, 4)[3]
    assert share == pytest.approx(40 / 120)  # its right side hidden: 40 of its 120 outline pixels
    r = DetectionRealism(miss_rate=0.0, occlusion_miss=1.0)
    found = _found_share(r, lambda t: Frame(t, hidden.rgb, depth, K, np.eye(4), segmentation=seg,
                                            objects=frame.objects))  # fmt: skip
    assert found == pytest.approx(1.0 - share, abs=0.06)


def test_confusions_are_look_alikes_at_their_rate():
    realism = DetectionRealism(labels="description", miss_rate=0.0, false_positive_rate=0.0,
                               confusion_rate=0.1)  # fmt: skip
    det = OracleDetector.from_realism(realism, seed=3)
    n, boxes = 600, {"apple": 0, "blue cup": 0, "book": 0}
    for k in range(n):
        for d in det.detect(scene(k / 15), ["red cup"]):
            x = d.center_px[0]
            key = "apple" if 100 < x < 140 else "blue cup" if 180 < x < 220 else "book" if x > 250 else None
            if key:
                boxes[key] += 1
                assert d.label == "red cup" and d.score >= 0.6  # confident, named as the query
    assert boxes["apple"] / n == pytest.approx(0.1, abs=0.03)  # same colour
    assert boxes["blue cup"] / n == pytest.approx(0.1, abs=0.03)  # same category
    assert boxes["book"] == 0  # neither


# --- association by position --------------------------------------------------------------------------


def _view(t, p_cam_objects, labels, jitter_px, rng):
    """A frame of a camera at the world origin (optical frame = world) and one box per object."""
    depth = np.zeros((240, 320), np.float32)
    dets = []
    for p, label in zip(p_cam_objects, labels, strict=True):
        u, v = project(np.asarray(p), K)
        r = 0.5 * 0.07 * K.fx / p[2]  # a 7 cm object
        y0, y1, x0, x1 = int(v - r), int(v + r), int(u - r), int(u + r)
        depth[y0 : y1 + 1, x0 : x1 + 1] = p[2] - 0.035
        box = tuple(float(c) for c in np.array([x0, y0, x1, y1]) + rng.normal(0, jitter_px, 4))
        dets.append(Detection(box, 0.8, label, label))
    return Frame(t, np.zeros((240, 320, 3), np.uint8), depth, K, np.eye(4)), dets


def test_the_world_model_associates_by_label_only_where_the_detector_names_instances():
    """The detector says how it names boxes, through the fault and latency wrappers the backend adds."""
    from dronevla_cli.backends.faulty import FaultyDetector
    from dronevla_cli.mission.world_model import association_for
    from dronevla_cli.perception.threaded import TimedDetector

    ideal = OracleDetector.from_realism(DetectionRealism(), 0)
    paper = OracleDetector.from_realism(DetectionRealism(labels="description"), 0)
    assert association_for(FaultyDetector(delayed(ideal, 0.06), [])) == "label"
    assert association_for(FaultyDetector(delayed(paper, 0.06), [])) == "position"
    assert association_for(TimedDetector(ideal)) == "position"  # a real model's wrapper: it describes


def test_two_objects_of_one_description_stay_two_tracks_labelled_by_majority():
    wm = WorldModel(associate_by="position")
    rng = np.random.default_rng(0)
    cups = [np.array([-0.1, 0.0, 2.0]), np.array([0.1, 0.0, 2.0])]  # two red cups 20 cm apart
    for k in range(20):
        labels = ["red cup", "red apple" if k % 7 == 3 else "red cup"]  # the second one now and then confused
        frame, dets = _view(k / 15, cups, labels, 1.5, rng)
        wm.add_detections(frame, dets, None)
    tracks = wm.objects.labels()
    assert len(tracks) == 2 and [wm.seen_descriptions[t] for t in tracks] == ["red cup", "red cup"]
    means = sorted(float(wm.objects.estimate(t)[0][0]) for t in tracks)
    assert means == pytest.approx([-0.1, 0.1], abs=0.02)
    # Labelled by instance ("label" association), the same views of one name would be one track.
    wm.target_label = tracks[1]
    frame, dets = _view(2.0, cups, ["red cup", "red cup"], 1.5, rng)
    (mine,) = wm.of_target(frame, dets)
    assert mine is dets[1]


# --- human pose ---------------------------------------------------------------------------------------


def _person_keypoints(p_xy, facing):
    from tests.perception.test_human import person

    return person(p_xy, facing)


def _person_frame(t, T_world_cam, kp):
    """Depth of a person: the body's surface about 10 cm in front of each joint, the wall behind."""
    depth = np.full((240, 320), 6.0, np.float32)
    p_cam = (np.linalg.inv(T_world_cam) @ np.column_stack([kp, np.ones(len(kp))]).T).T[:, :3]
    uv = project(p_cam, K)
    for (u, v), z in zip(uv, p_cam[:, 2], strict=True):
        if np.isfinite(u) and 0 <= u < 320 and 0 <= v < 240:
            depth[max(int(v) - 6, 0) : int(v) + 7, max(int(u) - 6, 0) : int(u) + 7] = z - 0.1
    return Frame(t, np.zeros((240, 320, 3), np.uint8), depth, K, T_world_cam)


def test_pose_lifted_through_depth_and_missed_from_behind_and_far():
    from tests.perception.test_human import camera_facing_person

    T = camera_facing_person((0.0, 0.0), 0.0, distance_m=3.0)
    facing_camera = _person_keypoints((0.0, 0.0), 0.0)
    back_to_camera = _person_keypoints((0.0, 0.0), math.pi)
    realism = PoseRealism(lift="depth", noise_px=2.5, miss_rate=0.0, back_miss_rate=0.4, max_range_m=4.5)
    est = SimPoseEstimator.from_realism(lambda: facing_camera, np.random.default_rng(0), realism)
    torsos = [
        torso_center(p)[0] for k in range(60) for p in est.estimate(_person_frame(k / 15, T, facing_camera))
    ]
    assert len(torsos) == 60  # facing the camera, near: never missed
    err = np.array(torsos)[:, 0] - 0.0  # x toward the camera: the depth sees the body's front
    assert 0.05 < float(np.mean(err)) < 0.15 and float(np.std(np.array(torsos)[:, 1])) < 0.03
    est = SimPoseEstimator.from_realism(lambda: back_to_camera, np.random.default_rng(1), realism)
    found = [bool(est.estimate(_person_frame(k / 15, T, back_to_camera))) for k in range(300)]
    assert np.mean(found) == pytest.approx(0.6, abs=0.07)
    far = camera_facing_person((0.0, 0.0), 0.0, distance_m=5.0)
    est = SimPoseEstimator.from_realism(lambda: facing_camera, np.random.default_rng(2), realism)
    assert est.estimate(_person_frame(0.0, far, facing_camera)) == []


# --- latency ------------------------------------------------------------------------------------------


def test_results_arrive_after_their_latency_with_their_frame():
    det = delayed(OracleDetector.from_realism(DetectionRealism(miss_rate=0.0), seed=1), 0.085)
    got = []
    for k in range(6):
        frame = scene(k / 15)
        dets = det.detect(frame, ["red cup"])
        got.append(None if det.result_frame is None else round(det.result_frame.t * 15))
        assert bool(dets) == (det.result_frame is not None)
    assert got == [None, None, 0, 1, 2, 3]  # 85 ms: the frame before last (frames every 67 ms)
    assert delayed(det.inner, 0.0) is det.inner


def test_rendered_depth_error_at_2_m_is_within_the_d435_band(renderer):
    """The sim camera under `paper`, facing a wall about 2 m away: its depth error's std near 2 m is the
    Intel formula's 15 mm (and within the datasheet's 2 %), against the same view rendered noise-free."""
    from dronevla_cli.config import with_realism
    from dronevla_cli.config.loader import load_world
    from dronevla_cli.sim.simulation import Simulation

    platform, path = load_platform()
    platform = with_realism(platform, "paper")
    with Simulation(platform, load_world(platform, path), seed=3) as sim:
        sim.teleport_drone(np.array([-2.0, 1.0, 1.5]), math.pi / 2)  # facing the north wall
        sim.advance_to(sim.t + 0.04)
        noisy = [sim.render(segmentation=False).depth_m for _ in range(2)]
        camera = sim.camera
        camera._depth = DepthRealism(base_m=0.0, quadratic_per_m=0.0)  # the same view without noise
        exact = sim.render(segmentation=False).depth_m
    near_2m = (np.abs(exact - 2.0) < 0.1) & (noisy[0] > 0) & (noisy[1] > 0)
    err = np.concatenate([(z - exact)[near_2m] for z in noisy])
    assert err.size > 10000
    assert abs(float(np.mean(err))) < 0.001
    assert float(np.std(err)) == pytest.approx(PAPER.depth.sigma_m(2.0), rel=0.1)
    assert float(np.std(err)) < 0.02 * 2.0
