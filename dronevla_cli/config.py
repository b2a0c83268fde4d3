"""YAML -> pydantic models for the platform config, worlds and missions.

Every error names the file, the line and the field, e.g.
`missions/x.yaml:12: timeouts_s.survey: Input should be greater than 0`.
Unknown keys are rejected so that a misspelt key never silently falls back to a default.
"""

from __future__ import annotations

from pathlib import Path as FsPath
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from dronevla_cli.resources import default_config_path, resolve_mission, resolve_shipped, shipped_mission
from dronevla_cli.yaml_load import YamlError, read_yaml

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Unit = Annotated[float, Field(ge=0, le=1)]
Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]

# The folder above the package: a checkout's root (models/, tests/). Shipped files: dronevla_cli.resources.
PROJECT_ROOT = FsPath(__file__).resolve().parent.parent


class ConfigError(Exception):
    """A config, world or mission file is wrong; `str()` is one line per problem, with file:line."""

    def __init__(self, path: FsPath | str, problems: list[str]):
        self.path = str(path)
        self.problems = problems
        super().__init__("\n".join(problems))


class Strict(BaseModel):
    # allow_inf_nan=False: "inf" or "nan" (even quoted) is refused in every float field.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# --- platform config (config/default.yaml) -------------------------------------------------------


class Rates(Strict):
    control_hz: Annotated[float, Field(ge=20, le=50)] = 50.0
    perception_hz: Annotated[float, Field(ge=1, le=30)] = 15.0
    physics_hz: Annotated[float, Field(ge=100, le=2000)] = 250.0

    @model_validator(mode="after")
    def _physics_multiple_of_control(self) -> Rates:
        ratio = self.physics_hz / self.control_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"physics_hz ({self.physics_hz:g}) must be a whole multiple of control_hz ({self.control_hz:g})"
            )
        return self


class DepthNoise(Strict):
    """Depth noise sigma = base_m + quadratic_per_m * z**2 (stereo depth error grows with range squared)."""

    base_m: NonNegFloat = 0.002
    quadratic_per_m: NonNegFloat = 0.004


class CameraMount(Strict):
    offset_m: Vec3 = (0.05, 0.0, 0.02)  # body FLU
    pitch_down_deg: Annotated[float, Field(ge=-10, le=60)] = 15.0


class CameraConfig(Strict):
    """A RealSense D435-like RGB-D camera, depth aligned to colour.

    `type`: sim (the dry-run renders it), realsense (pyrealsense2; `fps`, `serial`), or log (play
    back the frames of the mission log at `log`).
    """

    type: Literal["sim", "realsense", "log"] = "sim"
    fps: Annotated[int, Field(ge=6, le=90)] = 30
    serial: str | None = None  # a RealSense's serial number when several are plugged in
    log: str | None = None  # the .mcap whose frames a `log` camera plays back
    width: Annotated[int, Field(ge=64, le=1280)] = 320
    height: Annotated[int, Field(ge=48, le=720)] = 240
    fovy_deg: Annotated[float, Field(gt=10, lt=120)] = 58.0  # D435 depth vertical FOV
    depth_range_m: Vec2 = (0.1, 6.0)  # D435 min-Z is about 0.1 m at low resolution
    depth_noise: DepthNoise = DepthNoise()
    mount: CameraMount = CameraMount()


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


class DetectorConfig(Strict):
    """oracle: the sim's segmentation (noise, misses, false positives); grounding-dino: the real model."""

    type: Literal["oracle", "grounding-dino"] = "oracle"
    box_noise_px: NonNegFloat = 1.5
    miss_rate: Annotated[float, Field(ge=0, le=1)] = 0.05
    false_positive_rate: Annotated[float, Field(ge=0, le=1)] = 0.02
    # grounding-dino: a local folder (e.g. models/grounding-dino-tiny, relative to the project) or a hub id
    model: str = "IDEA-Research/grounding-dino-tiny"
    box_threshold: Annotated[float, Field(ge=0, le=1)] = 0.35
    text_threshold: Annotated[float, Field(ge=0, le=1)] = 0.25
    device: str | None = None  # None: cuda when present (fp16 there), else cpu
    max_hz: Annotated[float, Field(gt=0, le=60)] | None = None  # cap on the worker's rate (real flights)


class PoseEstimatorConfig(Strict):
    """sim: the simulated person's skeleton; mediapipe: MediaPipe Pose on the camera image."""

    type: Literal["sim", "mediapipe"] = "sim"
    noise_px: NonNegFloat = 1.0
    noise_world_m: NonNegFloat = 0.01
    model: str | None = None  # mediapipe: a PoseLandmarker .task bundle; None: the bundled model


# TinyVLA runtimes: torch (float32), torch-bf16 (bfloat16, compiled at start; about half the latency on
# a CPU with bfloat16 units, e.g. AMX), onnx (onnxruntime, float32), onnx-int8 (the grasp frame in int8
# on onnxruntime, vla/int8.py), openvino-bf16 (the grasp frame in bfloat16 on OpenVINO,
# vla/openvino_frame.py), auto (vla/runtime.py: openvino-bf16 on a CPU with bfloat16 units, else
# onnx-int8, where built for the checkpoint)
GraspRuntime = Literal["auto", "torch", "torch-bf16", "onnx", "onnx-int8", "openvino-bf16"]


class GraspPolicyConfig(Strict):
    """vla (the default): the shipped TinyVLA (or `checkpoint`), cross-checked by geometry; geometric:
    depth alone. The shipped checkpoint's first Close came inside the capture zone in 100 of 100
    missions and no Close was vetoed (README)."""

    type: Literal["vla", "geometric"] = "vla"
    runtime: GraspRuntime = "auto"  # vla only
    checkpoint: str | None = None  # vla only; default: the checkpoint shipped in the package
    # vla: close at P(close) >= threshold; default: the checkpoint's, calibrated on its validation split
    threshold: Annotated[float, Field(gt=0, lt=1)] | None = None
    veto: bool = True  # vla: the geometric policy may veto a Close it finds impossible
    confirm_frames: Annotated[int, Field(ge=1)] = 2  # vla: Close only after this many Close frames in a row


class PerceptionConfig(Strict):
    detector: DetectorConfig = DetectorConfig()
    pose_estimator: PoseEstimatorConfig = PoseEstimatorConfig()
    grasp_policy: GraspPolicyConfig = GraspPolicyConfig()


class PlatformConfig(Strict):
    backend: Literal["sim"] = "sim"
    world: str = "worlds/lab.yaml"  # relative to this config file's folder
    log_dir: str | None = None  # relative to this config file's folder; None: $DRONEVLA_LOG_DIR, else ./logs
    rates: Rates = Rates()
    camera: CameraConfig = CameraConfig()
    vehicle: VehicleConfig = VehicleConfig()
    gripper: GripperConfig = GripperConfig()
    perception: PerceptionConfig = PerceptionConfig()


# --- worlds (config/worlds/*.yaml) ----------------------------------------------------------------


class ObjectSpec(Strict):
    name: str
    category: str
    color: str | None = None
    synonyms: tuple[str, ...] = ()
    shape: Literal["cylinder", "box", "sphere"] = "cylinder"
    size_m: tuple[float, ...] = Field(
        min_length=1, max_length=3
    )  # cylinder (r, h); box (x, y, z); sphere (r,)
    mass_kg: Annotated[float, Field(gt=0, le=100)] = 0.1
    rgba: tuple[Unit, Unit, Unit, Unit] = (0.5, 0.5, 0.5, 1.0)
    graspable: bool = True

    @model_validator(mode="after")
    def _size_matches_shape(self) -> ObjectSpec:
        need = {"cylinder": 2, "box": 3, "sphere": 1}[self.shape]
        if len(self.size_m) != need:
            raise ValueError(f"a {self.shape} needs {need} size_m values, got {len(self.size_m)}")
        if any(s <= 0 for s in self.size_m):
            raise ValueError("size_m values must be positive")
        return self

    @property
    def height_m(self) -> float:
        return {"cylinder": self.size_m[-1], "box": self.size_m[-1], "sphere": 2 * self.size_m[0]}[self.shape]

    @property
    def footprint_radius_m(self) -> float:
        if self.shape == "box":
            return 0.5 * (self.size_m[0] ** 2 + self.size_m[1] ** 2) ** 0.5
        return self.size_m[0]


class TableSpec(Strict):
    center_m: Vec2 = (0.0, 0.0)
    size_m: Vec2 = (1.6, 0.9)
    height_m: PositiveFloat = 0.75
    edge_band_m: PositiveFloat = 0.18  # objects are placed within this band along the long edges


class PersonSpec(Strict):
    height_m: Annotated[float, Field(ge=1.4, le=2.1)] = 1.75
    body_radius_m: PositiveFloat = 0.25
    distance_from_table_m: PositiveFloat = 2.0  # from the table's edge
    distance_jitter_m: NonNegFloat = 0.2
    yaw_deg: Annotated[float, Field(ge=-360, le=360)] | None = None  # None: a random heading from the seed
    reach_m: PositiveFloat = 0.65  # shoulder to fingertips


class RoomSpec(Strict):
    size_m: Vec2 = (6.0, 6.0)
    height_m: PositiveFloat = 3.0


class WorldSpec(Strict):
    room: RoomSpec = RoomSpec()
    home_m: Vec2 = (-2.0, -2.0)
    table: TableSpec = TableSpec()
    objects: list[ObjectSpec] = Field(min_length=1)
    person: PersonSpec = PersonSpec()
    places: dict[str, Vec2] = {}

    @model_validator(mode="after")
    def _unique_names(self) -> WorldSpec:
        names = [o.name for o in self.objects]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"object names must be unique: {', '.join(dupes)}")
        return self


# --- missions (missions/*.yaml) --------------------------------------------------------------------

PHASES = (
    "preflight", "takeoff", "survey", "locate", "plan", "approach", "grasp", "deliver", "handover",
    "return", "land",
)  # fmt: skip


class Altitudes(Strict):
    takeoff_m: Annotated[float, Field(gt=0.3, le=2.8)] = 1.5
    survey_m: Annotated[float, Field(gt=0.3, le=2.8)] = 1.7
    transit_m: Annotated[float, Field(gt=0.3, le=2.8)] = 1.3


class Speeds(Strict):
    cruise_m_s: PositiveFloat = 0.6
    approach_m_s: PositiveFloat = 0.25
    survey_yaw_rate_rad_s: PositiveFloat = 0.6
    climb_m_s: PositiveFloat = 0.5


class HandoverSpec(Strict):
    distance_m: Annotated[float, Field(ge=0.4, le=1.2)] = 0.7
    chest_height_m: Annotated[float, Field(ge=0.8, le=1.6)] = 1.15
    release_reach_m: PositiveFloat = 0.1  # the wrist this close to the object releases it
    on_timeout: Literal["keep_and_return", "set_down"] = "keep_and_return"


class SafetySpec(Strict):
    clearance_m: PositiveFloat = 1.0  # horizontal distance, drone centre to the person's axis
    plan_margin_m: NonNegFloat = 0.15  # planned on top of the clearance, for tracking error
    geofence_margin_m: NonNegFloat = 0.4
    table_margin_m: NonNegFloat = 0.3
    battery_reserve_frac: Annotated[float, Field(ge=0, lt=1)] = 0.25
    link_degraded_s: PositiveFloat = 0.5  # no telemetry this long: hold position until it is back
    link_timeout_s: PositiveFloat = (
        3.0  # this long: the link is lost, failsafe (before the autopilot's own, 5 s)
    )
    detection_stale_s: PositiveFloat = 1.5
    failsafe: Literal["return", "land"] = "return"


class PlanningSpec(Strict):
    """The global planner's grid: cell size and search (both searches give paths of equal cost)."""

    grid_resolution_m: Annotated[float, Field(ge=0.005, le=0.25)] = 0.05  # the paper's 5 cm
    search: Literal["jps", "astar"] = "jps"  # jump point search, or plain A*


class Retries(Strict):
    grasp: Annotated[int, Field(ge=0, le=10)] = 3
    reacquire: Annotated[int, Field(ge=0, le=10)] = 2
    resurvey: Annotated[int, Field(ge=0, le=5)] = 1


class Timeouts(Strict):
    preflight: PositiveFloat = 5.0
    takeoff: PositiveFloat = 15.0
    survey: PositiveFloat = 40.0
    locate: PositiveFloat = 5.0
    plan: PositiveFloat = 5.0
    approach: PositiveFloat = 40.0
    grasp: PositiveFloat = 20.0
    deliver: PositiveFloat = 45.0
    handover: PositiveFloat = 30.0
    handover_release: PositiveFloat = 8.0
    reacquire: PositiveFloat = 6.0
    back_off: PositiveFloat = 8.0
    hold: PositiveFloat = 10.0  # link degraded: hover this long before treating the link as lost
    failsafe: PositiveFloat = 30.0
    return_: PositiveFloat = Field(45.0, alias="return")
    land: PositiveFloat = 20.0

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True, allow_inf_nan=False)

    def for_state(self, state: str) -> float:
        """The timeout of a state or its phase (`approach_align` falls back to `approach`)."""
        names = [state, *[state.rsplit("_", i)[0] for i in range(1, state.count("_") + 1)]]
        for name in names:
            key = "return_" if name == "return" else name
            if key in type(self).model_fields:
                return float(getattr(self, key))
        raise KeyError(f"no timeout for state {state!r}")


class MissionSpec(Strict):
    name: str
    description: str = ""
    task: Literal["fetch_to_person", "fetch_to_place", "survey"] = "fetch_to_person"
    place: str | None = None  # for fetch_to_place when the prompt names none
    phases: list[Literal[PHASES]] = list(PHASES)  # type: ignore[valid-type]
    altitudes: Altitudes = Altitudes()
    speeds: Speeds = Speeds()
    handover: HandoverSpec = HandoverSpec()
    safety: SafetySpec = SafetySpec()
    planning: PlanningSpec = PlanningSpec()
    retries: Retries = Retries()
    timeouts_s: Timeouts = Timeouts()
    survey_views: Annotated[int, Field(ge=1, le=8)] = 2
    max_mission_s: PositiveFloat = 300.0

    @model_validator(mode="after")
    def _phases_in_order(self) -> MissionSpec:
        order = [PHASES.index(p) for p in self.phases]
        if order != sorted(order) or len(set(order)) != len(order):
            raise ValueError(f"phases must be a subset of {list(PHASES)} in that order, each once")
        for must in ("takeoff", "land"):
            if must not in self.phases:
                raise ValueError(f"phases must include {must!r}")
        if self.task != "survey":
            missing = [p for p in ("survey", "locate", "plan", "approach", "grasp") if p not in self.phases]
            if missing:
                raise ValueError(f"a {self.task} mission needs the phases {missing}")
        if self.task == "fetch_to_person" and "handover" not in self.phases:
            raise ValueError("a fetch_to_person mission needs the 'handover' phase")
        return self


# --- loading with file:line errors -------------------------------------------------------------------


def _line_for(lines: dict[tuple, int], loc: tuple) -> int:
    loc = tuple(str(p) if not isinstance(p, int) else p for p in loc)
    while loc and loc not in lines:
        loc = loc[:-1]
    return lines.get(loc, 1)


def load_yaml_model(path: FsPath | str, model: type[BaseModel]) -> Any:
    """Read `path` (the bounded reader, dronevla_cli.yaml_load) into `model`; raise ConfigError with
    `file:line: field: message` for every problem."""
    path = FsPath(path)
    try:
        doc = read_yaml(path)
    except YamlError as exc:
        raise ConfigError(path, exc.problems) from None
    if not isinstance(doc.data, dict):
        raise ConfigError(path, [f"{path}:1: (top level): expected a mapping of keys at the top level"])
    try:
        return model.model_validate(doc.data)
    except ValidationError as exc:
        raise ConfigError(path, _problems(path, exc, doc.lines)) from None


def _problems(path: FsPath, exc: ValidationError, lines: dict[tuple, int]) -> list[str]:
    problems = []
    for err in exc.errors():
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        # Literal-list items carry a 'literal[...]' tag in the loc; keep only real keys/indices.
        loc = tuple(p for p in loc if not (isinstance(p, str) and p.startswith("literal[")))
        field = ".".join(str(p) for p in loc) or "(top level)"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key (misspelt?)"
        elif err["type"] == "finite_number":
            msg = "must be a finite number (not inf or nan)"
        problems.append(f"{path}:{_line_for(lines, loc)}: {field}: {msg}")
    return problems


def load_platform(path: FsPath | str | None = None) -> tuple[PlatformConfig, FsPath]:
    from dronevla_cli.feasibility import check_platform

    path = resolve_shipped(path) if path else default_config_path()
    platform = load_yaml_model(path, PlatformConfig)
    check_platform(platform, path)
    return platform, path


def load_world(
    platform: PlatformConfig, platform_path: FsPath, override: FsPath | str | None = None
) -> WorldSpec:
    """The world (`override`, else the config's), checked against the platform: it can exist and be flown."""
    from dronevla_cli.feasibility import check_world

    path = resolve_shipped(override) if override else (platform_path.parent / platform.world)
    world = load_yaml_model(path, WorldSpec)
    check_world(platform, world, path)
    return world


def load_mission(path: FsPath | str) -> MissionSpec:
    """A mission file by path, or a shipped one by name ("survey", "missions/survey.yaml")."""
    return load_yaml_model(resolve_mission(path), MissionSpec)


def default_mission_path() -> FsPath:
    return shipped_mission("fetch_and_handover")

