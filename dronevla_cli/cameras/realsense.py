"""Intel RealSense RGB-D camera (pyrealsense2): colour and depth aligned to colour, posed in the world.

    cam = RealSenseCamera(T_body_cam, clock=WallClock(), width=640, height=480, fps=30)
    cam.add_pose(tel.t, tel.p_world, tel.q_world_body)   # the backend feeds telemetry every tick
    frame = cam.latest()                                  # newest new frame, or None
    cam.close()

Depth is aligned to the colour stream by librealsense (`rs.align`), so one pixel is the same point
in both; the intrinsics and lens distortion are the colour stream profile's. The frame's time is
its device timestamp mapped onto our clock (`DeviceClockMapper`), and `T_world_cam` is the
vehicle pose interpolated at that time (`PoseHistory`) times the mounting extrinsic `T_body_cam`.
With no librealsense on the machine, or no camera plugged in, construction raises
`UnavailableError` saying which.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from dronevla_cli.cameras.timing import DeviceClockMapper, PoseHistory
from dronevla_cli.errors import UnavailableError
from dronevla_cli.types import CameraIntrinsics, Frame

# librealsense's rs2_distortion names -> ours (cameras/distortion.py)
DISTORTION_NAMES = {
    "none": "none",
    "brown_conrady": "brown_conrady",
    "inverse_brown_conrady": "inverse_brown_conrady",
    "modified_brown_conrady": "modified_brown_conrady",
}


def import_pyrealsense2():
    """pyrealsense2, or UnavailableError saying what is missing (the wheel, or librealsense's libraries)."""
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        if isinstance(exc, ModuleNotFoundError) and exc.name == "pyrealsense2":
            raise UnavailableError(
                "the RealSense camera needs pyrealsense2: pip install 'dronevla[perception]'"
            ) from None
        # The wheel is there but a system library it links is not (libusb on a bare machine).
        raise UnavailableError(
            f"pyrealsense2 is installed but cannot load librealsense ({exc}); install the missing "
            "library (e.g. `apt install libusb-1.0-0`) or use --camera sim / --camera log:PATH"
        ) from None
    return rs


def intrinsics_from_profile(intr: Any) -> CameraIntrinsics:
    """Our intrinsics from an `rs.intrinsics` (width, height, fx, fy, ppx, ppy, model, coeffs)."""
    model = str(intr.model).rsplit(".", 1)[-1]  # "distortion.brown_conrady" -> "brown_conrady"
    if model not in DISTORTION_NAMES:
        raise UnavailableError(
            f"the RealSense colour stream reports lens model {model!r}, which we cannot undo"
        )
    coeffs = tuple(float(c) for c in list(intr.coeffs)[:5])
    return CameraIntrinsics(
        int(intr.width),
        int(intr.height),
        float(intr.fx),
        float(intr.fy),
        float(intr.ppx),
        float(intr.ppy),
        DISTORTION_NAMES[model],
        coeffs,
    )


class RealSenseCamera:
    """`Camera` on a RealSense D4xx; `latest()` returns a frame at most once, None when nothing new came."""

    def __init__(
        self,
        T_body_cam: ArrayLike,  # noqa: N803 - transform naming convention
        clock: Any,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        serial: str | None = None,
        poses: PoseHistory | None = None,
    ) -> None:
        rs = import_pyrealsense2()
        self._rs = rs
        self.T_body_cam = np.asarray(T_body_cam, dtype=float)
        self.clock = clock
        self.poses = poses or PoseHistory()
        self.mapper = DeviceClockMapper()
        devices = rs.context().query_devices()
        if len(devices) == 0:
            raise UnavailableError(
                "no RealSense camera found (librealsense sees no device): plug a D4xx into a USB 3 port, "
                "or use --camera sim / --camera log:PATH"
            )
        config = rs.config()
        if serial:
            config.enable_device(serial)
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        self.pipeline = rs.pipeline()
        try:
            profile = self.pipeline.start(config)
        except RuntimeError as exc:
            raise UnavailableError(
                f"the RealSense camera would not start {width}x{height}@{fps}: {exc}"
            ) from None
        self.depth_scale_m = float(profile.get_device().first_depth_sensor().get_depth_scale())
        color = profile.get_stream(rs.stream.color).as_video_stream_profile()
        self.intrinsics = intrinsics_from_profile(color.get_intrinsics())
        self.align = rs.align(rs.stream.color)
        self.dropped = 0  # frames without a pose at their time

    def add_pose(self, t: float, p_world: ArrayLike, q_world_body: ArrayLike) -> None:
        """Feed one vehicle pose (our clock); frames are posed by interpolating these."""
        self.poses.add(t, p_world, q_world_body)

    def latest(self) -> Frame | None:
        """The newest frame since the last call, aligned and posed; None if none came or it has no pose."""
        frames = self.pipeline.poll_for_frames()
        if not frames:
            return None
        arrival = self.clock.now()
        aligned = self.align.process(frames)
        color, depth = aligned.get_color_frame(), aligned.get_depth_frame()
        if not color or not depth:
            return None
        t = self.mapper.to_clock(color.get_timestamp() / 1e3, arrival)
        T_world_body = self.poses.at(t)  # noqa: N806
        if T_world_body is None:
            self.dropped += 1
            return None
        rgb = np.asanyarray(color.get_data()).copy()
        depth_m = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(self.depth_scale_m)
        return Frame(
            t=t,
            rgb=rgb,
            depth_m=depth_m,
            intrinsics=self.intrinsics,
            T_world_cam=T_world_body @ self.T_body_cam,
        )

    def render(self, segmentation: bool = True) -> Frame | None:  # noqa: ARG002 - the sim camera's signature
        """The mission runner's camera call: `latest()`."""
        return self.latest()

    def close(self) -> None:
        """Stop the streams and release the device."""
        pipeline, self.pipeline = getattr(self, "pipeline", None), None
        if pipeline is not None:
            pipeline.stop()

    def __enter__(self) -> RealSenseCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
