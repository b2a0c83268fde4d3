"""The platform config (config/default.yaml): rates, camera, vehicle, gripper, perception.

    platform, path = load_platform()            # dronevla_cli.config.loader
    platform.perception.detector.type           # "oracle" | "grounding-dino"

A component with several implementations (camera, detector, pose estimator, grasp policy) has one
config class per implementation, chosen by its `type:` key (a pydantic discriminated union, LeRobot's
pattern): a key that belongs to another implementation is refused as unknown. A missing `type:` picks
the first implementation (the dry-run's).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Discriminator, Field, Tag, TypeAdapter, model_validator

from dronevla_cli.config.base import PositiveFloat, Strict, Vec2, Vec3
from dronevla_cli.config.realism import RealismConfig
from dronevla_cli.config.realism_perception import refuse_moved_keys


class Rates(Strict):
    control_hz: Annotated[float, Field(ge=20, le=50)] = 50.0
    perception_hz: Annotated[float, Field(ge=1, le=30)] = 15.0
    physics_hz: Annotated[float, Field(ge=100, le=2000)] = 250.0

    @model_validator(mode="after")
    def _physics_multiple_of_control(self) -> Rates:
        ratio = self.physics_hz / self.control_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"physics_hz ({self.physics_hz:g}) must be a whole multiple of "
                f"control_hz ({self.control_hz:g})"
            )
        return self


def _type_or(default: str) -> Discriminator:
    """The discriminator of a union on its members' `type` key; a mapping with no `type:` is `default`."""

    def pick(value: Any) -> str | None:
        if isinstance(value, dict):
            return str(value.get("type", default))
        return getattr(value, "type", None)

    return Discriminator(pick)


# --- camera -------------------------------------------------------------------------------------


class CameraMount(Strict):
    offset_m: Vec3 = (0.05, 0.0, 0.02)  # body FLU
    pitch_down_deg: Annotated[float, Field(ge=-10, le=60)] = 15.0


class _CameraBase(Strict):
    """A RealSense D435-like RGB-D camera, depth aligned to colour: what every implementation shares."""

    width: Annotated[int, Field(ge=64, le=1280)] = 320
    height: Annotated[int, Field(ge=48, le=720)] = 240
    fovy_deg: Annotated[float, Field(gt=10, lt=120)] = 58.0  # D435 depth vertical FOV
    depth_range_m: Vec2 = (0.1, 6.0)  # D435 min-Z is about 0.1 m at low resolution
    mount: CameraMount = CameraMount()  # the depth noise is the realism profile's (realism.depth)

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        return refuse_moved_keys("camera", data)


class SimCameraConfig(_CameraBase):
    """The dry-run renders the camera (MuJoCo)."""

    type: Literal["sim"] = "sim"


class RealSenseCameraConfig(_CameraBase):
    """An Intel RealSense over pyrealsense2."""

    type: Literal["realsense"] = "realsense"
    fps: Annotated[int, Field(ge=6, le=90)] = 30
    serial: str | None = None  # a RealSense's serial number when several are plugged in


class LogCameraConfig(_CameraBase):
    """Plays back the frames of the mission log at `log`."""

    type: Literal["log"] = "log"
    log: str | None = None  # the .mcap whose frames a `log` camera plays back


CameraConfig = Annotated[
    Annotated[SimCameraConfig, Tag("sim")]
    | Annotated[RealSenseCameraConfig, Tag("realsense")]
    | Annotated[LogCameraConfig, Tag("log")],
    _type_or("sim"),
]


# --- vehicle and gripper --------------------------------------------------------------------------


class BatteryConfig(Strict):
    endurance_s: PositiveFloat = 600.0  # flight time on a full pack at hover
    initial_frac: Annotated[float, Field(gt=0, le=1)] = 1.0


class VehicleConfig(Strict):
    mass_kg: PositiveFloat = 1.0
    arm_length_m: PositiveFloat = 0.12
    body_radius_m: PositiveFloat = 0.2  # frame plus propellers, for clearance and collision margins
    max_thrust_per_motor_n: PositiveFloat = 6.0
    max_speed_m_s: PositiveFloat = 1.5
    max_tilt_deg: Annotated[float, Field(gt=0, le=45)] = 25.0
    battery: BatteryConfig = BatteryConfig()


class CaptureZone(Strict):
    """Where an object's centre must be, in the gripper frame, when the fingers close."""

    forward_m: Vec2 = (-0.035, 0.035)
    lateral_m: PositiveFloat = 0.03
    vertical_m: PositiveFloat = 0.04


class GripperConfig(Strict):
    offset_m: Vec3 = (0.24, 0.0, -0.06)  # grasp point in body FLU
    max_opening_m: PositiveFloat = 0.14
    finger_length_m: PositiveFloat = 0.07
    close_time_s: PositiveFloat = 0.4
    capture_zone: CaptureZone = CaptureZone()


# --- perception -----------------------------------------------------------------------------------


class OracleDetectorConfig(Strict):
    """The sim's segmentation with noise, misses and false positives (perception/oracle.py)."""

    type: Literal["oracle"] = "oracle"  # its errors are the realism profile's (realism.detection)
    max_hz: Annotated[float, Field(gt=0, le=60)] | None = None  # cap on the worker's rate (real flights)

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        return refuse_moved_keys("perception.detector", data)


class GroundingDinoDetectorConfig(Strict):
    """The open-vocabulary Grounding DINO model (perception/grounding_dino.py)."""

    type: Literal["grounding-dino"] = "grounding-dino"
    # a local folder (e.g. models/grounding-dino-tiny, relative to the project) or a hub id
    model: str = "IDEA-Research/grounding-dino-tiny"
    box_threshold: Annotated[float, Field(ge=0, le=1)] = 0.35
    text_threshold: Annotated[float, Field(ge=0, le=1)] = 0.25
    device: str | None = None  # None: cuda when present (fp16 there), else cpu
    max_hz: Annotated[float, Field(gt=0, le=60)] | None = None  # cap on the worker's rate (real flights)


DetectorConfig = Annotated[
    Annotated[OracleDetectorConfig, Tag("oracle")]
    | Annotated[GroundingDinoDetectorConfig, Tag("grounding-dino")],
    _type_or("oracle"),
]


class SimPoseConfig(Strict):
    """The simulated person's skeleton, with noise."""

    type: Literal["sim"] = "sim"  # its errors are the realism profile's (realism.pose)

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        return refuse_moved_keys("perception.pose_estimator", data)


class MediaPipePoseConfig(Strict):
    """MediaPipe Pose on the camera image."""

    type: Literal["mediapipe"] = "mediapipe"
    model: str | None = None  # a PoseLandmarker .task bundle; None: the bundled model


PoseEstimatorConfig = Annotated[
    Annotated[SimPoseConfig, Tag("sim")] | Annotated[MediaPipePoseConfig, Tag("mediapipe")],
    _type_or("sim"),
]

# TinyVLA runtimes: torch (float32), torch-bf16 (bfloat16, compiled at start; about half the latency on
# a CPU with bfloat16 units, e.g. AMX), onnx (onnxruntime, float32), onnx-int8 (the grasp frame in int8
# on onnxruntime, vla/int8.py), openvino-bf16 (the grasp frame in bfloat16 on OpenVINO,
# vla/openvino_frame.py), openvino-student (the distilled 112 x 112 student's frame in float32 on
# OpenVINO, vla/student.py), auto (vla/runtime.py: openvino-bf16 on a CPU with bfloat16 units, else
# openvino-student where it ships for the checkpoint, else onnx-int8 where built for it, else torch)
GraspRuntime = Literal["auto", "torch", "torch-bf16", "onnx", "onnx-int8", "openvino-bf16", "openvino-student"]


class VlaGraspPolicyConfig(Strict):
    """The shipped TinyVLA (or `checkpoint`), cross-checked by geometry. The shipped checkpoint's first
    Close came inside the capture zone in 100 of 100 missions and no Close was vetoed (README)."""

    type: Literal["vla"] = "vla"
    runtime: GraspRuntime = "auto"
    checkpoint: str | None = None  # default: the checkpoint shipped in the package
    # close at P(close) >= threshold; default: the checkpoint's, calibrated on its validation split
    threshold: Annotated[float, Field(gt=0, lt=1)] | None = None
    veto: bool = True  # the geometric policy may veto a Close it finds impossible
    confirm_frames: Annotated[int, Field(ge=1)] = 2  # Close only after this many Close frames in a row


class GeometricGraspPolicyConfig(Strict):
    """Depth alone: close when the target's centre is inside the capture zone (vla/geometric.py)."""

    type: Literal["geometric"] = "geometric"


GraspPolicyConfig = Annotated[
    Annotated[VlaGraspPolicyConfig, Tag("vla")] | Annotated[GeometricGraspPolicyConfig, Tag("geometric")],
    _type_or("vla"),
]


class PerceptionConfig(Strict):
    detector: DetectorConfig = OracleDetectorConfig()
    pose_estimator: PoseEstimatorConfig = SimPoseConfig()
    grasp_policy: GraspPolicyConfig = VlaGraspPolicyConfig()

    # The sim backend always builds its own oracle detector and pose estimator (a real one chosen here
    # replaces them): their settings are the config's when they are the chosen ones, else the defaults.
    @property
    def sim_detector(self) -> OracleDetectorConfig:
        return self.detector if isinstance(self.detector, OracleDetectorConfig) else OracleDetectorConfig()

    @property
    def sim_pose_estimator(self) -> SimPoseConfig:
        return self.pose_estimator if isinstance(self.pose_estimator, SimPoseConfig) else SimPoseConfig()


class PlatformConfig(Strict):
    backend: Literal["sim"] = "sim"
    world: str = "worlds/lab.yaml"  # relative to this config file's folder
    log_dir: str | None = None  # relative to this config file's folder; None: $DRONEVLA_LOG_DIR, else ./logs
    rates: Rates = Rates()
    camera: CameraConfig = SimCameraConfig()
    vehicle: VehicleConfig = VehicleConfig()
    gripper: GripperConfig = GripperConfig()
    perception: PerceptionConfig = PerceptionConfig()
    realism: RealismConfig = RealismConfig()  # the sim's error models (config/realism.py)


# The union fields by their key, with the config class of each `type:` (loader.py strips the tag pydantic
# puts in an error's location, and `with_type` switches an implementation).
IMPLEMENTATIONS: dict[str, dict[str, type[Strict]]] = {
    key: {m.model_fields["type"].default: m for m in members}
    for key, members in {
        "camera": (SimCameraConfig, RealSenseCameraConfig, LogCameraConfig),
        "detector": (OracleDetectorConfig, GroundingDinoDetectorConfig),
        "pose_estimator": (SimPoseConfig, MediaPipePoseConfig),
        "grasp_policy": (VlaGraspPolicyConfig, GeometricGraspPolicyConfig),
    }.items()
}


def with_type(key: str, data: dict[str, Any], type_: str) -> dict[str, Any]:
    """The settings `data` of component `key` switched to implementation `type_`: the settings that
    implementation has too are kept, the others dropped (an unknown `type_` is left for validation)."""
    fields = IMPLEMENTATIONS[key].get(type_)
    keep = {k: v for k, v in data.items() if fields is None or k in fields.model_fields}
    return {**keep, "type": type_}


def grasp_policy_config(type_: str) -> Any:
    """The default config of the grasp policy `type_` ("vla" or "geometric")."""
    return TypeAdapter(GraspPolicyConfig).validate_python({"type": type_})
