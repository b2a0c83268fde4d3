"""RealSense camera: the message without librealsense or a device, frame timing and pose interpolation."""

import math

import numpy as np
import pytest

from dronevla_cli.cameras.realsense import RealSenseCamera, import_pyrealsense2, intrinsics_from_profile
from dronevla_cli.cameras.timing import DeviceClockMapper, PoseHistory, slerp
from dronevla_cli.clock import WallClock
from dronevla_cli.geometry import camera_mount_transform, quat_from_yaw, yaw_from_quat
from dronevla_cli.perception.errors import UnavailableError

pytestmark = pytest.mark.timeout(30)


def _librealsense():
    try:
        return import_pyrealsense2()
    except UnavailableError:
        return None


def test_no_librealsense_or_no_device_is_one_clear_message():
    # This machine has the pyrealsense2 wheel but not libusb, and no camera: either way, one line.
    with pytest.raises(UnavailableError) as exc:
        RealSenseCamera(camera_mount_transform((0.05, 0, 0.02), math.radians(15)), WallClock())
    msg = str(exc.value)
    assert "\n" not in msg
    try:
        import pyrealsense2  # noqa: F401
    except ModuleNotFoundError:  # no wheel at all (installed without the perception extra)
        assert "pip install 'dronevla[perception]'" in msg
    except ImportError:  # the wheel, but not the libraries it links (here: libusb)
        assert "cannot load librealsense" in msg and "--camera log:PATH" in msg
    else:  # librealsense loads: there is no camera on a CI machine
        assert "no RealSense camera found" in msg


@pytest.mark.skipif(_librealsense() is None, reason="librealsense cannot load on this machine")
def test_intrinsics_come_from_a_librealsense_profile():
    rs = _librealsense()
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = 640, 480, 615.2, 615.4, 321.1, 239.8
    intr.model = rs.distortion.inverse_brown_conrady
    intr.coeffs = [0.01, -0.02, 0.001, 0.002, 0.0]
    k = intrinsics_from_profile(intr)
    assert (k.width, k.fx, k.cy, k.distortion) == (
        640,
        pytest.approx(615.2),
        pytest.approx(239.8),
        "inverse_brown_conrady",
    )
    assert k.coeffs == pytest.approx((0.01, -0.02, 0.001, 0.002, 0.0))


def test_device_timestamps_map_onto_our_clock_by_the_least_delayed_frame():
    m = DeviceClockMapper(window=5)
    # Device clock 1000 s ahead of ours; transport delays 30, 12, 50, 12 ms.
    arrivals = [(1000.000, 0.030), (1000.033, 0.045), (1000.066, 0.116), (1000.100, 0.112)]
    got = [m.to_clock(d, a) for d, a in arrivals]
    assert got[0] == pytest.approx(0.000 + 0.030)  # only one frame seen: its delay is in the estimate
    assert got[1] == pytest.approx(0.033 + 0.012)
    assert got[2] == pytest.approx(0.066 + 0.012)  # a late frame does not move the estimate
    assert got[3] == pytest.approx(0.100 + 0.012)
    assert m.offset_s == pytest.approx(-1000.0 + 0.012)


def test_pose_interpolated_at_the_frame_time():
    h = PoseHistory(max_extrapolation_s=0.05)
    h.add(1.00, [0.0, 0.0, 1.0], quat_from_yaw(0.0))
    h.add(1.10, [1.0, 0.0, 1.0], quat_from_yaw(math.pi / 2))
    h.add(1.05, [9.0, 9.0, 9.0], quat_from_yaw(3.0))  # out of order: ignored
    T = h.at(1.025)  # noqa: N806
    assert T[:3, 3] == pytest.approx([0.25, 0.0, 1.0])
    from dronevla_cli.geometry import rotmat_to_quat

    assert yaw_from_quat(rotmat_to_quat(T[:3, :3])) == pytest.approx(math.pi / 8)
    assert h.at(0.99) is None  # before the history
    assert h.at(1.14)[:3, 3] == pytest.approx([1.0, 0.0, 1.0])  # just after: the newest pose
    assert h.at(1.2) is None  # too far past it to trust


def test_slerp_takes_the_short_way_round():
    from dronevla_cli.geometry import wrap_angle

    q0, q1 = quat_from_yaw(math.radians(170)), quat_from_yaw(math.radians(-170))
    mid = yaw_from_quat(slerp(q0, q1, 0.5))
    assert abs(float(wrap_angle(mid - math.pi))) < 1e-9  # through 180 deg, not through 0
    assert np.linalg.norm(slerp(q0, -q1, 0.3)) == pytest.approx(1.0)
