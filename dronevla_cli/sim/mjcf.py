"""Build the MuJoCo (MJCF) scene of a world: room, table, objects, person and the quadrotor.

    import numpy as np
    from dronevla_cli.config import PlatformConfig, WorldSpec, load_yaml_model
    from dronevla_cli.resources import shipped_world
    from dronevla_cli.sim.layout import sample_layout
    from dronevla_cli.sim.mjcf import build_scene_xml
    world = load_yaml_model(shipped_world("lab"), WorldSpec)
    xml = build_scene_xml(PlatformConfig(), world, sample_layout(world, np.random.default_rng(0)))

Names the simulation relies on (constants below): the drone body `drone` with free joint `drone_root`,
rotor sites `rotor_<fl|fr|rl|rr>` and motors of the same name, camera `onboard`, gripper body
`gripper_palm` with fingers `finger_l` / `finger_r` (slide joints and position actuators of those names)
and site `grasp_point`; objects are bodies `obj_<name>` with free joints and one geom of the same name;
the person is the mocap body `person` (legs, pelvis), its leaning torso `person_torso`, arms
`person_{upper_arm,forearm,hand}_<l|r>`; keypoint sites `kp_<landmark>` for all 33 MediaPipe landmarks;
welds `grip_<name>`, `hand_l_<name>`, `hand_r_<name>` (inactive) for every graspable object.

Collision groups (contype / conaffinity bits): 1 the static world, 2 the drone, 4 objects, 8 the person.
The drone touches everything; objects touch the world, the drone and each other; the person touches only
the drone (so it never falls, and an object it holds does not fight its hand), and the person's hands
and forearms pass through the palm and fingers (a hand takes the object from between them).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from dronevla_cli.airframe import (
    FINGER_HALF_HEIGHT_M,
    FINGER_MASS_KG,
    FINGER_THICKNESS_M,
    PALM_MASS_KG,
    DroneGeometry,
)
from dronevla_cli.config import (
    GripperConfig,
    PersonSpec,
    PlatformConfig,
    WorldSpec,
)
from dronevla_cli.geometry import camera_mount_transform, quat_from_yaw
from dronevla_cli.sim.layout import SceneLayout
from dronevla_cli.types import POSE_LANDMARKS

DRONE_BODY = "drone"
DRONE_JOINT = "drone_root"
ROTORS = ("fl", "fr", "rl", "rr")
CAMERA = "onboard"
PALM_BODY = "gripper_palm"
FINGERS = ("finger_l", "finger_r")
GRASP_SITE = "grasp_point"
PERSON_BODY = "person"
PERSON_HAND_BODY = {"l": "person_hand_l", "r": "person_hand_r"}
BYSTANDER_BODY = "bystander"  # a second person, only in a scene built with `bystander_xy`
BYSTANDER_SHIRT = "shirt_bystander"
CONTACT_SENSOR = "drone_contacts"
YAW_MOMENT_PER_N = 0.0201  # rotor drag torque per newton of thrust (Menagerie's Skydio X2)
MOTOR_TIME_CONSTANT_S = 0.02

_GROUP_WORLD, _GROUP_DRONE, _GROUP_OBJECT, _GROUP_PERSON = 1, 2, 4, 8
_BYSTANDER_MATERIAL = f'\n    <material name="{BYSTANDER_SHIRT}" rgba="0.75 0.3 0.12 1" reflectance="0"/>'


def object_body(name: str) -> str:
    return f"obj_{name}"


def grip_weld(name: str) -> str:
    return f"grip_{name}"


def hand_weld(side: str, name: str) -> str:
    return f"hand_{side}_{name}"


def keypoint_site(landmark: str) -> str:
    return f"kp_{landmark}"


def _f(*values: float) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


# --------------------------------------------------------------------------------------------------
# Person geometry (anthropometric ratios of height, after Drillis & Contini)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PersonGeometry:
    """Segment lengths and joint positions of the simulated person, in the person's frame (x forward,
    y to the person's left, z up, origin on the floor at the body axis)."""

    height: float
    hip_z: float  # the torso's lean hinge
    hip_y: float
    knee_z: float
    ankle_z: float
    shoulder_y: float
    shoulder_z: float
    upper_arm: float
    forearm: float
    hand: float
    scale: float  # height / 1.75 m, for the girths

    @staticmethod
    def from_spec(person: PersonSpec) -> PersonGeometry:
        h = person.height_m
        arm = person.reach_m  # shoulder to fingertips: upper arm 0.186 H, forearm 0.146 H, hand 0.108 H
        return PersonGeometry(
            height=h,
            hip_z=0.53 * h,
            hip_y=0.055 * h,
            knee_z=0.285 * h,
            ankle_z=0.039 * h,
            shoulder_y=0.115 * h,
            shoulder_z=0.818 * h,
            upper_arm=arm * 0.186 / 0.44,
            forearm=arm * 0.146 / 0.44,
            hand=arm * 0.108 / 0.44,
            scale=h / 1.75,
        )

    @property
    def grip_offset(self) -> float:
        """From the wrist to where the hand holds a thing (the palm's centre)."""
        return 0.45 * self.hand


# The arm joints, in chain order, for each side: shoulder abduction (about x), flexion (about y), elbow.
ARM_JOINTS = ("shoulder_abd", "shoulder_flex", "elbow")
LEAN_JOINT = "person_lean"
LEAN_RANGE = (0.0, 0.3)
# Rest pose: arms hang slightly away from the body with the elbows a little bent.
ARM_REST = {"l": (0.08, 0.0, -0.12), "r": (-0.08, 0.0, -0.12)}


def arm_joint(side: str, joint: str) -> str:
    return f"person_{joint}_{side}"


def arm_ranges(side: str) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """Joint ranges (rad) of ARM_JOINTS; abduction is positive away from the body on the left arm."""
    abd = (-1.0, 1.7) if side == "l" else (-1.7, 1.0)
    return (abd, (-2.8, 0.8), (-2.6, 0.0))


# --------------------------------------------------------------------------------------------------
# XML
# --------------------------------------------------------------------------------------------------


def _header(platform: PlatformConfig, world: WorldSpec, bystander: bool = False) -> str:
    cam = platform.camera
    sx, sy = world.room.size_m
    extent = math.sqrt(sx * sx + sy * sy + world.room.height_m**2)
    return f"""
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{1.0 / platform.rates.physics_hz:.9g}" integrator="implicitfast" gravity="0 0 -9.81">
    <flag sleep="enable"/>
  </option>
  <statistic extent="{extent:.4g}" center="0 0 1"/>
  <visual>
    <global offwidth="{max(640, cam.width)}" offheight="{max(480, cam.height)}"/>
    <!-- No shadows and no multisampling: software GL renders this 2-4x faster, and segmentation ids stay
         exact at edges. Coarser tessellation of round geoms for the same reason. -->
    <quality shadowsize="0" offsamples="0" numslices="16" numstacks="8" numquads="1"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <map znear="{0.05 / extent:.6g}" zfar="{3.0:.6g}"/>
  </visual>
  <asset>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.42 0.42 0.44" rgb2="0.5 0.5 0.52"
             width="256" height="256"/>
    <material name="floor" texture="floor" texrepeat="{sx:.3g} {sy:.3g}" reflectance="0"/>
    <material name="wall" rgba="0.82 0.8 0.76 1" reflectance="0"/>
    <material name="wood" rgba="0.55 0.4 0.26 1" reflectance="0"/>
    <material name="skin" rgba="0.87 0.7 0.58 1" reflectance="0"/>
    <material name="shirt" rgba="0.2 0.35 0.6 1" reflectance="0"/>{_BYSTANDER_MATERIAL if bystander else ""}
    <material name="trousers" rgba="0.18 0.18 0.22 1" reflectance="0"/>
    <material name="carbon" rgba="0.15 0.15 0.16 1" reflectance="0"/>
  </asset>
  <default>
    <site group="4" rgba="1 0 0 0.5"/>
    <default class="world">
      <geom contype="{_GROUP_WORLD}" conaffinity="0" friction="0.8 0.01 0.001"/>
    </default>
    <default class="drone">
      <geom contype="{_GROUP_DRONE}" conaffinity="{_GROUP_WORLD | _GROUP_OBJECT | _GROUP_PERSON}"
            material="carbon" friction="1.0 0.01 0.001"/>
    </default>
    <default class="drone_visual">
      <geom contype="0" conaffinity="0" material="carbon"/>
    </default>
    <default class="object">
      <geom contype="{_GROUP_OBJECT}" conaffinity="{_GROUP_WORLD | _GROUP_DRONE | _GROUP_OBJECT}"
            friction="1.0 0.01 0.001"/>
    </default>
    <default class="person">
      <geom contype="{_GROUP_PERSON}" conaffinity="{_GROUP_DRONE}" material="shirt"/>
    </default>
  </default>
"""


def _room(world: WorldSpec) -> str:
    sx, sy = world.room.size_m
    h = world.room.height_m
    t = 0.05  # half thickness of walls, floor slab and ceiling
    hx, hy = 0.5 * sx, 0.5 * sy
    lines = [
        f'<light name="key" pos="{_f(0.3 * hx, -0.3 * hy, h - 0.1)}" dir="0 0.2 -1" directional="true" '
        'castshadow="false" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>',
        f'<light name="fill" pos="{_f(-0.3 * hx, 0.3 * hy, h - 0.1)}" dir="0.3 -0.2 -1" directional="true" '
        'castshadow="false" diffuse="0.25 0.25 0.25" specular="0 0 0"/>',
        # A plane's third size is its rendering grid: 1 m cells, where 5 cm ones cost milliseconds a frame.
        f'<geom name="floor" class="world" type="plane" size="{_f(hx, hy, 1.0)}" material="floor"/>',
        f'<geom name="ceiling" class="world" type="box" pos="{_f(0, 0, h + t)}" size="{_f(hx, hy, t)}" '
        'material="wall"/>',
        f'<geom name="wall_east" class="world" type="box" pos="{_f(hx + t, 0, 0.5 * h)}" '
        f'size="{_f(t, hy + 2 * t, 0.5 * h)}" material="wall"/>',
        f'<geom name="wall_west" class="world" type="box" pos="{_f(-hx - t, 0, 0.5 * h)}" '
        f'size="{_f(t, hy + 2 * t, 0.5 * h)}" material="wall"/>',
        f'<geom name="wall_north" class="world" type="box" pos="{_f(0, hy + t, 0.5 * h)}" '
        f'size="{_f(hx, t, 0.5 * h)}" material="wall"/>',
        f'<geom name="wall_south" class="world" type="box" pos="{_f(0, -hy - t, 0.5 * h)}" '
        f'size="{_f(hx, t, 0.5 * h)}" material="wall"/>',
        # A third-person view for plots and debugging; the drone never uses it.
        f'<camera name="overview" pos="{_f(-0.9 * hx, -0.9 * hy, 0.8 * h)}" '
        f'xyaxes="{_f(1, -1, 0, 0.4, 0.4, 1)}" fovy="60"/>',
    ]
    return "\n    ".join(lines)


def _table(world: WorldSpec) -> str:
    table = world.table
    cx, cy = table.center_m
    sx, sy = table.size_m
    top_t = 0.02  # half thickness of the top
    leg = 0.025
    zt = table.height_m - top_t
    lines = [
        f'<geom name="table_top" class="world" type="box" pos="{_f(cx, cy, zt)}" '
        f'size="{_f(0.5 * sx, 0.5 * sy, top_t)}" material="wood"/>'
    ]
    for i, (ex, ey) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        x = cx + ex * (0.5 * sx - 0.06)
        y = cy + ey * (0.5 * sy - 0.06)
        lines.append(
            f'<geom name="table_leg{i}" class="world" type="box" pos="{_f(x, y, 0.5 * (zt - top_t))}" '
            f'size="{_f(leg, leg, 0.5 * (zt - top_t))}" material="wood"/>'
        )
    return "\n    ".join(lines)


def _objects(world: WorldSpec, layout: SceneLayout) -> str:
    lines = []
    for spec, placed in zip(world.objects, layout.objects, strict=True):
        name = object_body(spec.name)
        if spec.shape == "cylinder":
            geom = f'type="cylinder" size="{_f(spec.size_m[0], 0.5 * spec.size_m[1])}"'
        elif spec.shape == "box":
            geom = f'type="box" size="{_f(*(0.5 * s for s in spec.size_m))}"'
        else:
            # Rolling friction keeps a ball from creeping across the table on numerical noise.
            geom = f'type="sphere" size="{_f(spec.size_m[0])}" condim="6" friction="1.0 0.02 0.002"'
        q = quat_from_yaw(placed.yaw_rad)
        lines.append(
            f'<body name="{name}" pos="{_f(*placed.p_world)}" quat="{_f(*q)}">'
            f'<freejoint name="{name}"/>'
            f'<geom name="{name}" class="object" {geom} mass="{spec.mass_kg:.6g}" rgba="{_f(*spec.rgba)}"/>'
            "</body>"
        )
    return "\n    ".join(lines)


def _person_keypoints(g: PersonGeometry) -> dict[str, tuple[str, tuple[float, float, float]]]:
    """Each landmark's (body suffix, position in that body's frame)."""
    s = g.scale
    head_z = 0.935 * g.height - g.hip_z  # head centre, in the torso frame (origin at the hip hinge)
    hx, hy = 0.1 * s, 0.08 * s
    kp: dict[str, tuple[str, tuple[float, float, float]]] = {
        "nose": ("torso", (hx + 0.008 * s, 0.0, head_z - 0.01 * s)),
        "mouth_left": ("torso", (0.92 * hx, 0.025 * s, head_z - 0.05 * s)),
        "mouth_right": ("torso", (0.92 * hx, -0.025 * s, head_z - 0.05 * s)),
    }
    for side, sign in (("left", 1.0), ("right", -1.0)):
        kp[f"{side}_eye_inner"] = ("torso", (0.93 * hx, sign * 0.016 * s, head_z + 0.03 * s))
        kp[f"{side}_eye"] = ("torso", (0.9 * hx, sign * 0.032 * s, head_z + 0.03 * s))
        kp[f"{side}_eye_outer"] = ("torso", (0.82 * hx, sign * 0.048 * s, head_z + 0.03 * s))
        kp[f"{side}_ear"] = ("torso", (0.0, sign * hy, head_z))
        b = side[0]
        kp[f"{side}_shoulder"] = (f"upper_arm_{b}", (0.0, 0.0, 0.0))
        kp[f"{side}_elbow"] = (f"forearm_{b}", (0.0, 0.0, 0.0))
        kp[f"{side}_wrist"] = (f"hand_{b}", (0.0, 0.0, 0.0))
        # The hand hangs along -z, palm inwards, thumb forward.
        kp[f"{side}_index"] = (f"hand_{b}", (0.02 * s, -sign * 0.005 * s, -0.75 * g.hand))
        kp[f"{side}_pinky"] = (f"hand_{b}", (-0.02 * s, -sign * 0.005 * s, -0.65 * g.hand))
        kp[f"{side}_thumb"] = (f"hand_{b}", (0.035 * s, -sign * 0.012 * s, -0.4 * g.hand))
        y = sign * g.hip_y
        kp[f"{side}_hip"] = ("root", (0.0, y, g.hip_z))
        kp[f"{side}_knee"] = ("root", (0.0, y, g.knee_z))
        kp[f"{side}_ankle"] = ("root", (0.0, y, g.ankle_z))
        kp[f"{side}_heel"] = ("root", (-0.05 * s, y, 0.012 * s))
        kp[f"{side}_foot_index"] = ("root", (0.2 * s, y, 0.012 * s))
    assert set(kp) == set(POSE_LANDMARKS)
    return kp


def _person(world: WorldSpec, layout: SceneLayout) -> str:
    """The person who asks: a mocap body whose torso leans and whose arms reach (joints, actuators)."""
    return _person_body(world, layout.person_xy, layout.person_yaw_rad, PERSON_BODY, keypoint_site, True)


def bystander_site(landmark: str) -> str:
    return f"{BYSTANDER_BODY}_kp_{landmark}"


def _bystander(world: WorldSpec, xy: tuple[float, float], yaw_rad: float) -> str:
    """A second person (fault `second_person_enters`): the same body and keypoint sites, rigid (no joints),
    in another shirt, its geoms named `bystander_*`."""
    return _person_body(world, xy, yaw_rad, BYSTANDER_BODY, bystander_site, False)


def _person_arm(g: PersonGeometry, side: str, prefix: str, sites: Callable[[str], str], articulated: bool,
                shirt: str) -> str:  # fmt: skip
    """One arm's bodies: upper arm, forearm, hand (with their hinges and keypoint sites when articulated)."""
    sign = 1.0 if side == "l" else -1.0
    s = g.scale
    sh_z = g.shoulder_z - g.hip_z
    abd, flex, elbow = (arm_joint(side, j) for j in ARM_JOINTS)
    r_abd, r_flex, r_elbow = arm_ranges(side)
    shoulder, elbow_dyn = 'damping="25" armature="0.05"', 'damping="8" armature="0.02"'
    hand_body = PERSON_HAND_BODY[side] if articulated else f"{prefix}_hand_{side}"

    def joint(xml: str) -> str:
        return xml if articulated else ""

    return (
        f'<body name="{prefix}_upper_arm_{side}" pos="{_f(0, sign * g.shoulder_y, sh_z)}" gravcomp="1">'
        + joint(f'<joint name="{abd}" type="hinge" axis="1 0 0" range="{_f(*r_abd)}" {shoulder}/>')
        + joint(f'<joint name="{flex}" type="hinge" axis="0 1 0" range="{_f(*r_flex)}" {shoulder}/>')
        + f'<geom name="{prefix}_upper_arm_{side}" class="person" type="capsule"{shirt} '
        f'fromto="{_f(0, 0, -0.02 * s, 0, 0, -g.upper_arm + 0.02 * s)}" size="{0.045 * s:.4g}"/>'
        f"{sites(f'upper_arm_{side}')}"
        f'<body name="{prefix}_forearm_{side}" pos="{_f(0, 0, -g.upper_arm)}" gravcomp="1">'
        + joint(f'<joint name="{elbow}" type="hinge" axis="0 1 0" range="{_f(*r_elbow)}" {elbow_dyn}/>')
        + f'<geom name="{prefix}_forearm_{side}" class="person" type="capsule" material="skin" '
        f'fromto="{_f(0, 0, -0.01 * s, 0, 0, -g.forearm + 0.01 * s)}" size="{0.036 * s:.4g}"/>'
        f"{sites(f'forearm_{side}')}"
        f'<body name="{hand_body}" pos="{_f(0, 0, -g.forearm)}" gravcomp="1">'
        f'<geom name="{prefix}_hand_{side}" class="person" type="box" material="skin" '
        f'pos="{_f(0, 0, -0.5 * g.hand)}" size="{_f(0.045 * s, 0.014 * s, 0.5 * g.hand)}"/>'
        f"{sites(f'hand_{side}')}"
        "</body></body></body>"
    )


def _person_body(world: WorldSpec, xy: tuple[float, float], yaw_rad: float, prefix: str,
                 site_name: Callable[[str], str], articulated: bool) -> str:  # fmt: skip
    g = PersonGeometry.from_spec(world.person)
    s = g.scale
    kp = _person_keypoints(g)
    shirt = "" if articulated else f' material="{BYSTANDER_SHIRT}"'

    def sites(body: str) -> str:
        return "".join(
            f'<site name="{site_name(name)}" pos="{_f(*pos)}" size="0.01"/>'
            for name, (b, pos) in kp.items()
            if b == body
        )

    def joint(xml: str) -> str:
        return xml if articulated else ""

    torso_top = 0.80 * g.height - g.hip_z
    neck_top = 0.87 * g.height - g.hip_z
    head_z = 0.935 * g.height - g.hip_z
    foot_cx = 0.5 * (-0.055 * s + 0.21 * s)

    legs = []
    for side, sign in (("l", 1.0), ("r", -1.0)):
        y = sign * g.hip_y
        legs.append(
            f'<geom name="{prefix}_thigh_{side}" class="person" type="capsule" material="trousers" '
            f'fromto="{_f(0, y, g.hip_z - 0.03 * s, 0, y, g.knee_z)}" size="{0.07 * s:.4g}"/>'
            f'<geom name="{prefix}_shin_{side}" class="person" type="capsule" material="trousers" '
            f'fromto="{_f(0, y, g.knee_z, 0, y, g.ankle_z + 0.03 * s)}" size="{0.05 * s:.4g}"/>'
            f'<geom name="{prefix}_foot_{side}" class="person" type="box" material="trousers" '
            f'pos="{_f(foot_cx, y, 0.035 * s)}" size="{_f(0.133 * s, 0.045 * s, 0.035 * s)}"/>'
        )
    q = quat_from_yaw(yaw_rad)
    return (
        f'<body name="{prefix}" mocap="true" pos="{_f(*xy, 0)}" quat="{_f(*q)}">'
        + "".join(legs)
        + f'<geom name="{prefix}_pelvis" class="person" type="box" material="trousers" '
        f'pos="{_f(0, 0, g.hip_z)}" size="{_f(0.1 * s, 0.15 * s, 0.07 * s)}"/>'
        + sites("root")
        + f'<body name="{prefix}_torso" pos="{_f(0, 0, g.hip_z)}" gravcomp="1">'
        + joint(
            f'<joint name="{LEAN_JOINT}" type="hinge" axis="0 1 0" range="{_f(*LEAN_RANGE)}" '
            'damping="250" armature="0.5"/>'
        )
        + f'<geom name="{prefix}_chest" class="person" type="box"{shirt} '
        f'pos="{_f(0, 0, 0.5 * torso_top + 0.03 * s)}" '
        f'size="{_f(0.11 * s, 0.16 * s, 0.5 * torso_top - 0.03 * s)}"/>'
        f'<geom name="{prefix}_neck" class="person" type="capsule" material="skin" '
        f'fromto="{_f(0, 0, torso_top, 0, 0, neck_top)}" size="{0.05 * s:.4g}"/>'
        f'<geom name="{prefix}_head" class="person" type="ellipsoid" material="skin" '
        f'pos="{_f(0, 0, head_z)}" size="{_f(0.1 * s, 0.08 * s, 0.115 * s)}"/>'
        + sites("torso")
        + _person_arm(g, "l", prefix, sites, articulated, shirt)
        + _person_arm(g, "r", prefix, sites, articulated, shirt)
        + "</body></body>"
    )


def _gripper(g: DroneGeometry, grip: GripperConfig) -> str:
    """The palm body with its grasp site and the two slide fingers (MJCF), in the drone body's frame."""
    px, py, pz = g.palm_pos
    ft, fh = FINGER_THICKNESS_M, FINGER_HALF_HEIGHT_M
    fingers = []
    for name, sign in zip(FINGERS, (1.0, -1.0), strict=True):
        fingers.append(
            f'<body name="{name}" pos="{_f(g.palm_face_x, sign * (g.finger_open_y + ft), 0)}">'
            f'<inertial pos="{_f(0.5 * grip.finger_length_m, 0, 0)}" mass="{FINGER_MASS_KG}" '
            'diaginertia="1e-5 1e-5 1e-5"/>'
            f'<joint name="{name}" type="slide" axis="{_f(0, -sign, 0)}" range="{_f(0, g.finger_travel)}" '
            'damping="4" armature="0.01"/>'
            f'<geom name="drone_{name}" class="drone" type="box" '
            f'pos="{_f(0.5 * grip.finger_length_m, 0, 0)}" size="{_f(0.5 * grip.finger_length_m, ft, fh)}" '
            # Frictionless fingers (condim 1, and priority so it wins over the object's condim): they push
            # what they touch but can never carry it by friction. Only a close with the object in the
            # capture zone holds it (the weld), so a close too early or too late truly misses.
            'condim="1" priority="1" rgba="0.85 0.85 0.88 1"/>'
            "</body>"
        )
    palm = (
        f'<body name="{PALM_BODY}" pos="{_f(px, py, pz)}">'
        f'<inertial pos="0 0 0" mass="{PALM_MASS_KG}" diaginertia="2e-5 2e-5 2e-5"/>'
        # A slim rail along the fingers' tops: the camera above looks past it at what is being grasped.
        f'<geom name="drone_palm" class="drone" type="box" pos="{_f(0, 0, fh - 0.006)}" '
        f'size="{_f(0.008, g.finger_open_y + 2 * ft + 0.004, 0.006)}" rgba="0.3 0.3 0.32 1"/>'
        f'<site name="{GRASP_SITE}" '
        f'pos="{_f(g.grasp_pos[0] - px, g.grasp_pos[1] - py, g.grasp_pos[2] - pz)}" '
        'size="0.01"/>' + "".join(fingers) + "</body>"
    )
    return palm


def _drone(platform: PlatformConfig, layout: SceneLayout) -> str:
    g = DroneGeometry.from_config(platform.vehicle, platform.gripper, platform.camera)
    cam = platform.camera
    z0 = -g.leg_bottom_z - 0.0005  # standing on its legs, in contact from the first step
    q = quat_from_yaw(layout.home_yaw_rad)
    R_body_opt = camera_mount_transform(cam.mount.offset_m, math.radians(cam.mount.pitch_down_deg))[:3, :3]  # noqa: N806
    # A MuJoCo camera looks along its -z with y up: its axes are optical x and -optical y.
    xyaxes = _f(*R_body_opt[:, 0], *(-R_body_opt[:, 1]))
    cx, cy, cz = cam.mount.offset_m

    parts = [
        f'<inertial pos="{_f(*g.body_com)}" mass="{g.body_mass:.6g}" diaginertia="{_f(*g.body_inertia)}"/>',
        f'<geom name="drone_frame" class="drone" type="box" size="{_f(g.frame_half_x, 0.045, 0.02)}"/>',
    ]
    d = platform.vehicle.arm_length_m / math.sqrt(2.0)
    za = g.rotor_z - 0.016
    for name, (ex, ey) in (("a", (1, 1)), ("b", (1, -1))):
        parts.append(
            f'<geom name="drone_arm_{name}" class="drone" type="capsule" '
            f'fromto="{_f(-d * ex, -d * ey, za, d * ex, d * ey, za)}" size="0.008"/>'
        )
    for name, (x, y) in zip(ROTORS, g.rotor_xy, strict=True):
        parts.append(
            f'<geom name="drone_rotor_{name}" class="drone" type="cylinder" pos="{_f(x, y, g.rotor_z)}" '
            f'size="{_f(g.rotor_radius, 0.004)}" rgba="0.6 0.6 0.65 0.35"/>'
            f'<geom class="drone_visual" type="cylinder" pos="{_f(x, y, g.rotor_z - 0.01)}" '
            'size="0.012 0.008"/>'
            f'<site name="rotor_{name}" pos="{_f(x, y, g.rotor_z)}" size="0.01"/>'
        )
    # The front feet sit well back: hovering at a grasp just outside the table, they stay clear of its edge.
    for i, (fx, ey) in enumerate(((0.045, 1), (0.045, -1), (-0.075, 1), (-0.075, -1))):
        parts.append(
            f'<geom name="drone_leg{i}" class="drone" type="capsule" '
            f'fromto="{_f(0.6 * fx, 0.04 * ey, -0.015, fx, 0.075 * ey, g.leg_bottom_z + 0.006)}" '
            'size="0.006"/>'
        )
    px, py, pz = g.palm_pos
    strut = _f(0.6 * g.frame_half_x, py, -0.015, px - 0.006, py, pz + FINGER_HALF_HEIGHT_M - 0.006)
    parts.append(
        f'<geom name="drone_gripper_arm" class="drone" type="capsule" fromto="{strut}" size="0.005"/>'
    )
    parts.append(
        f'<geom class="drone_visual" type="box" pos="{_f(cx - 0.018, cy, cz)}" size="0.012 0.04 0.012" '
        'rgba="0.1 0.1 0.1 1"/>'
    )
    parts.append(
        f'<camera name="{CAMERA}" pos="{_f(cx, cy, cz)}" xyaxes="{xyaxes}" fovy="{cam.fovy_deg:.6g}"/>'
    )

    palm = _gripper(g, platform.gripper)
    hx, hy = layout.home_m
    return (
        f'<body name="{DRONE_BODY}" pos="{_f(hx, hy, z0)}" quat="{_f(*q)}">'
        f'<freejoint name="{DRONE_JOINT}"/>' + "".join(parts) + palm + "</body>"
    )


def _excludes() -> str:
    """The person's hands and forearms pass through the gripper: a hand takes the object from between the
    fingers in a handover (they still meet the frame, rotors and legs)."""
    lines = []
    for side in ("l", "r"):
        for person in (PERSON_HAND_BODY[side], f"person_forearm_{side}"):
            for gripper in (PALM_BODY, *FINGERS):
                lines.append(f'<exclude body1="{person}" body2="{gripper}"/>')
    return "\n    ".join(lines)


def _equalities(world: WorldSpec) -> str:
    lines = []
    for spec in world.objects:
        if not spec.graspable:
            continue
        body = object_body(spec.name)
        # An explicit relpose (overwritten when the weld is switched on) keeps mj_setConst off these welds.
        for weld, body1 in (
            (grip_weld(spec.name), PALM_BODY),
            (hand_weld("l", spec.name), PERSON_HAND_BODY["l"]),
            (hand_weld("r", spec.name), PERSON_HAND_BODY["r"]),
        ):
            lines.append(
                f'<weld name="{weld}" body1="{body1}" body2="{body}" relpose="0 0 0 1 0 0 0" active="false" '
                'solref="0.01 1"/>'
            )
    return "\n    ".join(lines)


def _actuators(platform: PlatformConfig) -> str:
    g = DroneGeometry.from_config(platform.vehicle, platform.gripper, platform.camera)
    fmax = platform.vehicle.max_thrust_per_motor_n
    lines = []
    for name, sign in zip(ROTORS, g.rotor_yaw_sign, strict=True):
        lines.append(
            f'<general name="motor_{name}" site="rotor_{name}" '
            f'gear="{_f(0, 0, 1, 0, 0, sign * YAW_MOMENT_PER_N)}" '
            f'ctrlrange="{_f(0, fmax)}" dyntype="filterexact" dynprm="{MOTOR_TIME_CONSTANT_S}" gainprm="1"/>'
        )
    for name in FINGERS:
        lines.append(
            f'<position name="{name}" joint="{name}" kp="300" ctrlrange="{_f(0, g.finger_travel)}" '
            'forcerange="-6 6"/>'
        )
    lines.append(
        f'<position name="{LEAN_JOINT}" joint="{LEAN_JOINT}" kp="3000" ctrlrange="{_f(*LEAN_RANGE)}"/>'
    )
    for side in ("l", "r"):
        for joint, kp, rng in zip(ARM_JOINTS, (300, 300, 100), arm_ranges(side), strict=True):
            name = arm_joint(side, joint)
            lines.append(f'<position name="{name}" joint="{name}" kp="{kp}" ctrlrange="{_f(*rng)}"/>')
    return "\n    ".join(lines)


def build_scene_xml(platform: PlatformConfig, world: WorldSpec, layout: SceneLayout,
                    bystander_xy: tuple[float, float] | None = None) -> str:  # fmt: skip
    """The whole scene as one MJCF string; timestep 1 / physics_hz. The drone starts landed at home.
    `bystander_xy`: a second person stands there (facing +x; the scene without it is unchanged)."""
    extra = "" if bystander_xy is None else "\n    " + _bystander(world, bystander_xy, 0.0)
    return f"""<mujoco model="dronevla">
{_header(platform, world, bystander_xy is not None)}
  <worldbody>
    {_room(world)}
    {_table(world)}
    {_objects(world, layout)}
    {_person(world, layout)}{extra}
    {_drone(platform, layout)}
  </worldbody>
  <contact>
    {_excludes()}
  </contact>
  <equality>
    {_equalities(world)}
  </equality>
  <actuator>
    {_actuators(platform)}
  </actuator>
  <sensor>
    <contact name="{CONTACT_SENSOR}" subtree1="{DRONE_BODY}" data="found" reduce="mindist"/>
  </sensor>
</mujoco>
"""
