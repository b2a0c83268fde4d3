"""MediaPipe Pose on a real photograph (scikit-image's astronaut): shoulders, facing, world lifting."""

import math

import numpy as np
import pytest

pytest.importorskip("mediapipe")
skimage_data = pytest.importorskip("skimage.data")

from dronevla_cli.geometry import wrap_angle  # noqa: E402
from dronevla_cli.perception.errors import UnavailableError  # noqa: E402
from dronevla_cli.perception.human import human_yaw  # noqa: E402
from dronevla_cli.perception.mediapipe_pose import (  # noqa: E402
    MediaPipePose,
    disambiguate_facing,
    face_visible,
    handover_side,
    swap_sides,
)
from dronevla_cli.types import LANDMARK_INDEX, CameraIntrinsics, Frame, HumanPose  # noqa: E402

pytestmark = pytest.mark.timeout(60)

# The camera at 1.5 m looking east (+x): optical z -> +x, optical x (right) -> -y, optical y (down) -> -z.
T_WORLD_CAM = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 1.5], [0, 0, 0, 1]], dtype=float)
CAMERA_XYZ = T_WORLD_CAM[:3, 3]
# At 2 m a 1000 px focal length makes her shoulders 0.39 m apart: a person's size, as MediaPipe's
# metric world landmarks assume.
F_PX = 1000.0


def _frame(rgb: np.ndarray, depth_m: float | np.ndarray = 2.0) -> Frame:
    h, w = rgb.shape[:2]
    depth = np.broadcast_to(np.asarray(depth_m, np.float32), (h, w)).copy()
    return Frame(0.5, rgb, depth, CameraIntrinsics(w, h, F_PX, F_PX, (w - 1) / 2, (h - 1) / 2), T_WORLD_CAM)


@pytest.fixture(scope="module")
def estimator():
    with MediaPipePose(static_image_mode=True) as est:
        yield est


@pytest.fixture(scope="module")
def astronaut():
    return skimage_data.astronaut()


@pytest.fixture(scope="module")
def pose(estimator, astronaut) -> HumanPose:
    poses = estimator.estimate(_frame(astronaut))
    assert len(poses) == 1
    return poses[0]


def test_both_shoulders_found_and_she_faces_the_camera(pose, estimator):
    assert pose.visible("left_shoulder", 0.9) and pose.visible("right_shoulder", 0.9)
    assert face_visible(pose)
    assert not estimator.last_swapped  # MediaPipe's own sides already agree with her face
    # Her torso's colours, to tell her from anyone else in view (a hue-saturation histogram, summing to 1).
    assert pose.appearance is not None and float(pose.appearance.sum()) == pytest.approx(1.0, abs=1e-5)
    # Facing the camera, her left shoulder is on the image's right.
    assert pose.px("left_shoulder")[0] > pose.px("right_shoulder")[0] + 100
    yaw = human_yaw(pose)
    assert yaw is not None
    # The camera looks along +x, so facing it is facing -x: yaw pi (flat depth: exactly the image plane).
    assert abs(float(wrap_angle(yaw - math.pi))) < math.radians(20)


def test_keypoints_are_lifted_to_the_world_with_depth(pose):
    for name in ("left_shoulder", "right_shoulder", "nose"):
        p = pose.world(name)
        assert p[0] == pytest.approx(2.0, abs=1e-6)  # the depth, along the camera's axis
        u, v = pose.px(name)
        assert p[1] == pytest.approx(-(u - 255.5) / F_PX * 2.0, abs=1e-6)
        assert p[2] == pytest.approx(1.5 - (v - 255.5) / F_PX * 2.0, abs=1e-6)
    # Her left shoulder is to the camera's right (-y), and the nose above the shoulders.
    assert pose.world("left_shoulder")[1] < pose.world("right_shoulder")[1]
    assert pose.world("nose")[2] > pose.world("left_shoulder")[2]


def test_keypoints_without_depth_take_mediapipe_world_offsets(estimator, astronaut):
    depth = np.full(astronaut.shape[:2], 2.0, np.float32)
    depth[350:, :] = 0.0  # no depth on her lower half (hips at v ~ 500)
    (p,) = estimator.estimate(_frame(astronaut, depth))
    hip = p.world("left_hip")
    assert np.all(np.isfinite(p.keypoints_world))
    assert hip[0] == pytest.approx(2.0, abs=0.3)  # about as deep as the rest of her
    assert hip[2] < p.world("left_shoulder")[2] - 0.3  # and below the shoulders (0.46 m in MediaPipe)
    assert estimator.estimate(_frame(astronaut, 0.0)) == []  # no depth anywhere: no world position


def test_mirrored_photo_still_faces_the_camera(estimator, astronaut):
    (p,) = estimator.estimate(_frame(np.ascontiguousarray(astronaut[:, ::-1])))
    assert abs(float(wrap_angle(human_yaw(p) - math.pi))) < math.radians(20)


def test_a_visible_face_decides_the_facing_direction(pose):
    swapped = swap_sides(pose)  # what MediaPipe may report for a person seen from behind
    assert abs(float(wrap_angle(human_yaw(swapped)))) < math.radians(20)  # would face away
    fixed, did = disambiguate_facing(swapped, CAMERA_XYZ)
    assert did and abs(float(wrap_angle(human_yaw(fixed) - math.pi))) < math.radians(20)
    # Without a visible face the same shoulders mean she faces away.
    vis = pose.visibility.copy()
    vis[[LANDMARK_INDEX[n] for n in ("nose", "left_eye", "right_eye")]] = 0.05
    faceless = HumanPose(pose.t, pose.keypoints_px, pose.keypoints_world, vis)
    away, did = disambiguate_facing(faceless, CAMERA_XYZ)
    assert did and abs(float(wrap_angle(human_yaw(away)))) < math.radians(20)


def test_handover_side_is_the_hand_held_out(pose):
    kp = pose.keypoints_world.copy()
    vis = pose.visibility.copy()
    for side in ("left", "right"):
        w, s = LANDMARK_INDEX[f"{side}_wrist"], LANDMARK_INDEX[f"{side}_shoulder"]
        kp[w] = kp[s] + [0.0, 0.0, -0.5]  # both arms down
        vis[w] = 1.0
    hanging = HumanPose(pose.t, pose.keypoints_px, kp, vis)
    assert handover_side(hanging) is None
    kp[LANDMARK_INDEX["right_wrist"]] = kp[LANDMARK_INDEX["right_shoulder"]] + [-0.4, 0.0, -0.1]  # towards -x
    assert handover_side(HumanPose(pose.t, pose.keypoints_px, kp, vis)) == "right"


def test_a_missing_task_model_says_where_to_get_it(tmp_path):
    with pytest.raises(UnavailableError, match=r"pose_landmarker_full.task.*--pose-model"):
        MediaPipePose(str(tmp_path / "pose_landmarker_full.task"))
    (tmp_path / "broken.task").write_bytes(b"not a model bundle")
    with pytest.raises(UnavailableError, match=r"MediaPipe cannot load .*broken.task: .*zip"):
        MediaPipePose(str(tmp_path / "broken.task"))  # the Tasks PoseLandmarker is what reads it
