"""The simulated world: MuJoCo physics, the flight controller, the camera, the gripper and the person.

    import numpy as np
    from dronevla_cli.config import PlatformConfig, WorldSpec, load_yaml_model
    from dronevla_cli.resources import shipped_world
    from dronevla_cli.sim.simulation import Simulation
    from dronevla_cli.types import Setpoint
    sim = Simulation(PlatformConfig(), load_yaml_model(shipped_world("lab"), WorldSpec), seed=7)
    sim.motors_enabled = True
    sim.set_position_setpoint(Setpoint(p_world=np.array([-2.2, -2.2, 1.5]), yaw_rad=0.0))
    sim.advance_to(5.0)
    frame = sim.render()

Time is sim time only (`sim.t`, seconds since the start); `advance_to(t)` steps the physics at
`rates.physics_hz`, running the flight controller every physics step and the slower work (gripper,
person, battery, registered tick callbacks such as the sim vehicle's autopilot) every
physics_hz / control_hz steps.

Randomness: one `np.random.default_rng(seed)` spawns independent child generators, in this order,
for the layout, the depth noise and everything else (`sim.rng`), so a new draw in one never shifts
another. The same seed and the same calls give the same run, step for step.

Grasping: when the fingers finish closing (close_time_s after set_gripper(True)) the graspable object
whose centre is inside GripperConfig.capture_zone (gripper frame: x forward, y left, z up, about the
`grasp_point` site) is welded to the palm: a weld equality, defined inactive in the MJCF, whose
relative pose is set to the pose at that moment, so the object neither jumps nor slips. Otherwise the
fingers close on nothing (an object in their way is pushed physically). Opening releases the weld at
once; if a wrist of the person is within `handover_reach_m` of the object then, the object is welded to
that hand instead (the handover), else it falls.

Collisions: a contact of a drone part (frame, arms, rotors, legs, gripper) with anything else is
recorded once when it starts (contacts that stop for under 0.1 s count as one). Not collisions: the
landing legs touching the floor slower than `hard_landing_m_s`; the gripper touching the object it
holds, has just released (1 s), or that sits in its capture zone (the one being grasped); the gripper
strut touching the person's hand or forearm while the person reaches or holds what it was given (hands
and forearms pass through the palm and fingers, so that a hand can take an object from between them).
An object the drone carries is not a drone part: it may rest on the table while being lifted.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from dronevla_cli.sim.gl import ensure_gl_backend

ensure_gl_backend()  # MuJoCo reads MUJOCO_GL once, on import

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from dronevla_cli.airframe import DroneGeometry  # noqa: E402
from dronevla_cli.config import MissionSpec, PlatformConfig, WorldSpec  # noqa: E402
from dronevla_cli.sim.camera import SimCamera  # noqa: E402
from dronevla_cli.sim.controller import GRAVITY_M_S2, CascadedController  # noqa: E402
from dronevla_cli.sim.layout import SceneLayout, sample_layout  # noqa: E402
from dronevla_cli.sim.mjcf import (  # noqa: E402
    ARM_JOINTS,
    ARM_REST,
    BYSTANDER_BODY,
    CONTACT_SENSOR,
    DRONE_BODY,
    DRONE_JOINT,
    FINGERS,
    GRASP_SITE,
    LEAN_JOINT,
    LEAN_RANGE,
    PALM_BODY,
    PERSON_BODY,
    PERSON_HAND_BODY,
    ROTORS,
    PersonGeometry,
    arm_joint,
    arm_ranges,
    build_scene_xml,
    bystander_site,
    grip_weld,
    hand_weld,
    keypoint_site,
    object_body,
)
from dronevla_cli.types import POSE_LANDMARKS, Frame, Setpoint  # noqa: E402

_CONTACT_DEBOUNCE_S = 0.1
_RELEASE_GRACE_S = 1.0
_CAPTURE_CONTACT_MARGIN_M = 0.03
_ARM_SPEED_RAD_S = 1.0  # the person's joints move at most this fast: a reach takes about a second
_LEAN_SPEED_RAD_S = 0.4
_LANDED_SPEED_M_S = 0.2
_PERSON_HAND = "person_hand"
BYSTANDER_WAIT_M = 1.0  # the bystander waits this far outside the room until they walk in


class DroneState(NamedTuple):
    """Ground truth of the vehicle at sim time `t`; unpacks as (p, v, q, yaw, landed, ...)."""

    p_world: np.ndarray  # (3,) m, body origin (= centre of mass)
    v_world: np.ndarray  # (3,) m/s
    q_world_body: np.ndarray  # (4,) w, x, y, z
    yaw_rad: float
    landed: bool  # standing on its legs (on the floor or anything else) and slower than 0.2 m/s
    floor_contact: bool  # some drone part touched the floor in the last physics step
    w_body: np.ndarray  # (3,) rad/s, body FLU
    t: float


@dataclass(frozen=True)
class CollisionEvent:
    """A contact between a drone part and something, at its onset."""

    t: float
    drone_part: str  # e.g. "rotor_fl", "frame", "leg2", "finger_l", "palm", "gripper_arm"
    other: str  # "table", "wall", "ceiling", "floor", "person" or an object's name
    speed_m_s: float  # the drone's speed at the onset


def _geom_label(name: str) -> str:
    if name.startswith("table_"):
        return "table"
    if name.startswith("wall_"):
        return "wall"
    if name.startswith(("person_hand_", "person_forearm_")):
        return _PERSON_HAND  # reported as "person"; the gripper may touch it in a handover
    if name.startswith(("person_", "bystander_")):
        return "person"  # the bystander's hands too: only the requester's take the object
    if name.startswith("obj_"):
        return name[len("obj_") :]
    return name or "world"


def arm_ik(g: PersonGeometry, side: str, target: np.ndarray) -> tuple[float, float, float, float]:
    """(lean, abduction, flexion, elbow) in rad that bring the hand's grip point to `target`.

    `target` is in the person's frame (x forward, y left, z up, origin on the floor at the body axis).
    The torso leans forward (up to LEAN_RANGE) only as far as needed; an unreachable target is pointed at
    with the arm straight (the reach is limited by the arm's length).
    """
    l1, l2 = g.upper_arm, g.forearm + g.grip_offset
    reach = 0.98 * (l1 + l2)
    sy = g.shoulder_y if side == "l" else -g.shoulder_y
    h = g.shoulder_z - g.hip_z
    tx, ty, tz = float(target[0]), float(target[1]), float(target[2])
    lean = LEAN_RANGE[0]
    for lean in np.linspace(LEAN_RANGE[0], LEAN_RANGE[1], 15):
        if math.dist((tx, ty, tz), (h * math.sin(lean), sy, g.hip_z + h * math.cos(lean))) <= reach:
            break
    lean = float(lean)
    c, s = math.cos(lean), math.sin(lean)
    dx0, dy, dz0 = tx - h * s, ty - sy, tz - (g.hip_z + h * c)
    dx, dz = c * dx0 - s * dz0, s * dx0 + c * dz0  # into the leaning torso's frame
    # Abduction puts the target in the arm's bending plane (the branch with |abd| < pi/2).
    abd = math.atan(dy / -dz) if abs(dz) > 1e-9 else math.copysign(0.5 * math.pi, dy)
    px = dx
    pz = -math.sin(abd) * dy + math.cos(abd) * dz
    dist = min(max(math.hypot(px, pz), abs(l1 - l2) + 1e-3), reach)
    cos_elbow = (dist * dist - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    elbow = -math.acos(min(max(cos_elbow, -1.0), 1.0))
    psi = math.atan2(-px, -pz)
    flex = psi - math.atan2(l2 * math.sin(elbow), l1 + l2 * math.cos(elbow))
    flex = math.remainder(flex, math.tau)
    (a_lo, a_hi), (f_lo, f_hi), (e_lo, e_hi) = arm_ranges(side)
    return (
        lean,
        min(max(abd, a_lo), a_hi),
        min(max(flex, f_lo), f_hi),
        min(max(elbow, e_lo), e_hi),
    )


def _sample_layout(world: WorldSpec, mission: MissionSpec | None, rng: np.random.Generator) -> SceneLayout:
    """The seeded layout, under the mission's handover and clearance rules when there is a mission."""
    rules = {}
    if mission is not None:
        rules = {
            "clearance_m": mission.safety.clearance_m,
            "handover_distance_m": mission.handover.distance_m,
            "geofence_margin_m": mission.safety.geofence_margin_m,
        }
    return sample_layout(world, rng, **rules)


class Simulation:
    """The whole simulated world for one seed. See the module docstring for what it models."""

    def __init__(
        self,
        platform: PlatformConfig,
        world: WorldSpec,
        seed: int,
        *,
        mission: MissionSpec | None = None,
        layout: SceneLayout | None = None,
        handover_reach_m: float | None = None,
        hard_landing_m_s: float = 0.7,
        bystander: bool = False,
    ):
        """`mission` (optional) sets the layout's handover and clearance rules and the handover reach;
        `bystander`: a second person in the scene, waiting outside the room (BYSTANDER_WAIT_M beyond the
        east wall) until a fault walks them in (`move_bystander`). Without it the scene is unchanged."""
        rates = platform.rates
        ratio = rates.physics_hz / rates.control_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"physics_hz ({rates.physics_hz:g}) must be a whole multiple of "
                f"control_hz ({rates.control_hz:g})"
            )
        self.platform = platform
        self.world = world
        self.seed = int(seed)
        if handover_reach_m is None:
            handover_reach_m = mission.handover.release_reach_m if mission is not None else 0.1
        self.handover_reach_m = float(handover_reach_m)
        self.hard_landing_m_s = float(hard_landing_m_s)
        layout_rng, noise_rng, self.rng = np.random.default_rng(self.seed).spawn(3)
        self.layout = layout if layout is not None else _sample_layout(world, mission, layout_rng)
        self.geometry = DroneGeometry.from_config(platform.vehicle, platform.gripper, platform.camera)
        self.person_geometry = PersonGeometry.from_spec(world.person)
        wait_xy = (0.5 * world.room.size_m[0] + BYSTANDER_WAIT_M, 0.0) if bystander else None
        self.xml = build_scene_xml(platform, world, self.layout, bystander_xy=wait_xy)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._dt = float(self.model.opt.timestep)
        self._decimation = int(round(ratio))
        self._control_dt = self._dt * self._decimation
        self._step = 0
        self._index_drone_and_person()
        self._index_objects(world)
        self._index_drone_parts()
        self._init_vehicle(platform)
        self._init_gripper_and_person()
        self._tick_callbacks: list[Callable[[float], None]] = []
        self._camera: SimCamera | None = None
        self._camera_rng = noise_rng
        mujoco.mj_forward(self.model, self.data)
        self._kinematics_current = True
        self._scan_contacts()  # the drone starts standing on the floor

    def _index_drone_and_person(self) -> None:
        """The model's addresses of the drone's joint, motors, fingers and sites, and the person's."""
        m = self.model
        self._qadr = int(m.joint(DRONE_JOINT).qposadr[0])
        self._vadr = int(m.joint(DRONE_JOINT).dofadr[0])
        motor_ids = [m.actuator(f"motor_{r}").id for r in ROTORS]
        assert motor_ids == list(range(motor_ids[0], motor_ids[0] + 4)), "motors must be consecutive"
        self._motor0 = motor_ids[0]
        self._motor_act0 = int(m.actuator_actadr[motor_ids[0]])
        self._finger_act = [m.actuator(f).id for f in FINGERS]
        self._grasp_site = m.site(GRASP_SITE).id
        self._palm_body = m.body(PALM_BODY).id
        self._person_mocap = int(m.body_mocapid[m.body(PERSON_BODY).id])
        self._hand_body = {side: m.body(b).id for side, b in PERSON_HAND_BODY.items()}
        self._wrist_site = {
            "l": m.site(keypoint_site("left_wrist")).id,
            "r": m.site(keypoint_site("right_wrist")).id,
        }
        self._shoulder_site = {
            "l": m.site(keypoint_site("left_shoulder")).id,
            "r": m.site(keypoint_site("right_shoulder")).id,
        }
        self._kp_sites = np.array([m.site(keypoint_site(n)).id for n in POSE_LANDMARKS])
        self._person_act = [m.actuator(LEAN_JOINT).id] + [
            m.actuator(arm_joint(side, j)).id for side in ("l", "r") for j in ARM_JOINTS
        ]
        self._contact_adr = int(m.sensor_adr[m.sensor(CONTACT_SENSOR).id])
        self._bystander_mocap: int | None = None
        if m.nmocap > 1:
            self._bystander_mocap = int(m.body_mocapid[m.body(BYSTANDER_BODY).id])
            self._bystander_kp_sites = np.array([m.site(bystander_site(n)).id for n in POSE_LANDMARKS])

    def _index_objects(self, world: WorldSpec) -> None:
        """Each object's body, joint addresses and welds (to the gripper, to either hand)."""
        m = self.model
        self.object_names: tuple[str, ...] = tuple(o.name for o in world.objects)
        self._graspable = {o.name for o in world.objects if o.graspable}
        self._obj_half_extents = {o.name: 0.5 * np.asarray(o.size_m, dtype=float) for o in world.objects
                                  if o.shape == "box"}  # fmt: skip
        self._obj_body = {n: m.body(object_body(n)).id for n in self.object_names}
        self._obj_qadr = {n: int(m.joint(object_body(n)).qposadr[0]) for n in self.object_names}
        self._obj_vadr = {n: int(m.joint(object_body(n)).dofadr[0]) for n in self.object_names}
        self._grip_eq = {n: m.equality(grip_weld(n)).id for n in self._graspable}
        self._hand_eq = {(s, n): m.equality(hand_weld(s, n)).id for s in ("l", "r") for n in self._graspable}

    def _index_drone_parts(self) -> None:
        """Which drone part each geom is (-1: not the drone) and what every geom is called in an event."""
        m = self.model
        drone_root = m.body(DRONE_BODY).id
        self._part_names: list[str] = []
        self._geom_part = np.full(m.ngeom, -1, dtype=np.int32)
        self._geom_label: list[str] = []
        for gid in range(m.ngeom):
            name = m.geom(gid).name or ""
            body = int(m.geom_bodyid[gid])
            if int(m.body_rootid[body]) == drone_root and name.startswith("drone_"):
                self._geom_part[gid] = len(self._part_names)
                self._part_names.append(name[len("drone_") :])
            self._geom_label.append(_geom_label(name))
        self._gripper_parts = {
            i for i, n in enumerate(self._part_names) if n in ("palm", "gripper_arm", *FINGERS)
        }
        self._leg_parts = {i for i, n in enumerate(self._part_names) if n.startswith("leg")}
        self._active_contacts: dict[tuple[int, str], int] = {}
        self._floor_contact = False
        self._leg_support = False  # the legs stand on something (the floor, the table): landed when still
        self._collisions: list[CollisionEvent] = []
        self._state_cache: DroneState | None = None  # drone_state() until the next physics step
        self._finger_qadr = [int(m.jnt_qposadr[m.joint(f).id]) for f in FINGERS]

    def _init_vehicle(self, platform: PlatformConfig) -> None:
        """The flight controller, motors off, the battery full (or as configured)."""
        self.controller = CascadedController(platform.vehicle, self.geometry, self._dt)
        self._motors_enabled = False
        self._battery_frac = float(platform.vehicle.battery.initial_frac)
        self.battery_drain_factor = 1.0  # fault injection: a pack that drains faster than expected
        self._drone_body = self.model.body("drone").id
        self._hover_thrust_n = platform.vehicle.mass_kg * GRAVITY_M_S2
        self._thrust_sum = 0.0

    def _init_gripper_and_person(self) -> None:
        """The gripper open and empty; the person at rest, arms down."""
        # Gripper: 0 open .. 1 closed, ramped over close_time_s.
        self._grip_target = 0.0
        self._grip_progress = 0.0
        self._grip_check_pending = False
        self._held: str | None = None
        self._person_held: tuple[str, str] | None = None  # (side, object)
        self._released_at: dict[str, float] = {}

        # Person: actuator targets (lean, then l/r abduction, flexion, elbow) and where the hand reaches.
        self._person_rest = [LEAN_RANGE[0], *ARM_REST["l"], *ARM_REST["r"]]
        self._person_ctrl = list(self._person_rest)
        self._reach_side: str | None = None
        self._reach_target: np.ndarray | None = None
        for aid, value in zip(self._person_act, self._person_ctrl, strict=True):
            self.data.ctrl[aid] = value
        self._set_person_joints_to_ctrl()

    # --- time ------------------------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Sim time (s) since the start."""
        return self._step * self._dt

    @property
    def physics_dt(self) -> float:
        return self._dt

    @property
    def control_dt(self) -> float:
        return self._control_dt

    def restart_clock(self) -> None:
        """Sim time back to 0 where the drone stands now (the ArduPilot backend: its EKF warm-up on the
        pad is not mission time). Only before anything has happened: nothing else keeps old times."""
        self._step = 0
        self._state_cache = None
        self._released_at.clear()
        self._collisions.clear()

    def add_tick_callback(self, fn: Callable[[float], None]) -> None:
        """Call `fn(t)` at every control tick, before that tick's physics steps (an autopilot hook)."""
        self._tick_callbacks.append(fn)

    def advance_to(self, t: float) -> None:
        """Step until sim time reaches `t` (to the next physics step at or after it); never goes back."""
        target = math.ceil(t / self._dt - 1e-6)
        if target <= self._step:
            return
        m, d, ctl = self.model, self.data, self.controller
        qpos, qvel, ctrl, sensordata = d.qpos, d.qvel, d.ctrl, d.sensordata
        qa, va, m0, sa, dec = self._qadr, self._vadr, self._motor0, self._contact_adr, self._decimation
        step = mujoco.mj_step
        while self._step < target:
            if self._step % dec == 0:
                self._control_tick()
            qp = qpos[qa : qa + 7].tolist()
            qv = qvel[va : va + 6].tolist()
            f = ctl.update(qp[0:3], qv[0:3], qp[3:7], qv[3:6])
            if self._battery_frac <= 0.0:
                f = (0.0, 0.0, 0.0, 0.0)
            ctrl[m0 : m0 + 4] = f
            self._thrust_sum += f[0] + f[1] + f[2] + f[3]
            step(m, d)
            self._step += 1
            self._kinematics_current = False
            self._state_cache = None
            if sensordata[sa] > 0.0 or self._active_contacts:
                self._scan_contacts()
            else:
                self._floor_contact = self._leg_support = False

    def _control_tick(self) -> None:
        t = self.t
        if self._motors_enabled:
            drain = (
                self._thrust_sum
                * self._dt
                / (self._hover_thrust_n * self.platform.vehicle.battery.endurance_s)
            )
            self._battery_frac = max(self._battery_frac - drain * self.battery_drain_factor, 0.0)
        self._thrust_sum = 0.0
        for fn in self._tick_callbacks:
            fn(t)
        self._gripper_tick()
        self._person_tick()

    def _sync(self) -> None:
        """Bring bodies, sites and cameras up to the current qpos (mj_step leaves them one step old)."""
        if not self._kinematics_current:
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_camlight(self.model, self.data)
            self._kinematics_current = True

    # --- flight ----------------------------------------------------------------------------------------

    @property
    def motors_enabled(self) -> bool:
        """Armed: the motors spin (at idle until a setpoint arrives)."""
        return self._motors_enabled

    @motors_enabled.setter
    def motors_enabled(self, on: bool) -> None:
        if on and not self._motors_enabled:
            self.controller.set_idle()
        elif not on:
            self.controller.set_off()
        self._motors_enabled = bool(on)

    def set_position_setpoint(self, sp: Setpoint) -> None:
        """Fly to / track `sp` (ignored by the motors while disarmed, remembered for when armed)."""
        self.controller.set_position_setpoint(sp)

    def set_velocity_setpoint(self, v_world: np.ndarray, yaw_rate_rad_s: float) -> None:
        self.controller.set_velocity_setpoint(v_world, yaw_rate_rad_s, self.drone_state().yaw_rad)

    def drone_state(self) -> DroneState:
        """The truth now. Computed once per physics step (a tick asks for it ten times): its arrays are
        read-only, shared by every caller until the next step."""
        if self._state_cache is not None:
            return self._state_cache
        qa, va = self._qadr, self._vadr
        qpos, qvel = self.data.qpos, self.data.qvel
        p, q, v, w = qpos[qa : qa + 3].copy(), qpos[qa + 3 : qa + 7].copy(), qvel[va : va + 3].copy(), \
            qvel[va + 3 : va + 6].copy()  # fmt: skip
        for a in (p, q, v, w):
            a.flags.writeable = False
        qw, qx, qy, qz = q.tolist()
        vx, vy, vz = v.tolist()
        self._state_cache = DroneState(
            p_world=p,
            v_world=v,
            q_world_body=q,
            yaw_rad=math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz)),
            landed=self._leg_support and math.sqrt(vx * vx + vy * vy + vz * vz) < _LANDED_SPEED_M_S,
            floor_contact=self._floor_contact,
            w_body=w,
            t=self.t,
        )
        return self._state_cache

    def teleport_drone(self, p_world: np.ndarray, yaw_rad: float = 0.0, *, armed: bool = True) -> None:
        """Put the drone at rest at `p_world` (tests, fault set-ups); armed, it holds there.

        An object it holds moves with it.
        """
        qa, va = self._qadr, self._vadr
        d = self.data
        self._state_cache = None
        if self._held is not None:
            rel, qrel = self._relative_pose(self._palm_body, self._obj_body[self._held])
        d.qpos[qa : qa + 3] = p_world
        d.qpos[qa + 3 : qa + 7] = [math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad)]
        d.qvel[va : va + 6] = 0.0
        self._kinematics_current = False
        if self._held is not None:
            self._sync()
            oa, ova = self._obj_qadr[self._held], self._obj_vadr[self._held]
            d.qpos[oa : oa + 3] = d.xpos[self._palm_body] + d.xmat[self._palm_body].reshape(3, 3) @ rel
            q = np.empty(4)
            mujoco.mju_mulQuat(q, d.xquat[self._palm_body], qrel)
            d.qpos[oa + 3 : oa + 7] = q
            d.qvel[ova : ova + 6] = 0.0
            self._kinematics_current = False
        self.motors_enabled = armed
        if armed:
            d.act[self._motor_act0 : self._motor_act0 + 4] = 0.25 * self._hover_thrust_n
            self.controller.reset()
            self.set_position_setpoint(Setpoint(p_world=np.asarray(p_world, dtype=float), yaw_rad=yaw_rad))

    # --- battery ---------------------------------------------------------------------------------------

    @property
    def battery_frac(self) -> float:
        """Remaining charge 0..1; drains with thrust (a full pack lasts battery.endurance_s at hover).
        At 0 the motors stop."""
        return self._battery_frac

    def set_battery_frac(self, frac: float) -> None:
        self._battery_frac = min(max(float(frac), 0.0), 1.0)

    # --- camera ----------------------------------------------------------------------------------------

    @property
    def camera(self) -> SimCamera:
        """The onboard camera (its renderer is created on first use)."""
        if self._camera is None:
            self._camera = SimCamera(
                self.model, self.data, self.platform.camera, self.world.objects, rng=self._camera_rng,
                depth=self.platform.realism.active()[1].depth,
            )  # fmt: skip
        return self._camera

    def render(self, segmentation: bool = True) -> Frame:
        """A Frame from the onboard camera at the current sim time (no segmentation: one GL pass less)."""
        self._sync()
        return self.camera.render(self.t, segmentation=segmentation)

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- gripper ---------------------------------------------------------------------------------------

    def set_gripper(self, closed: bool) -> None:
        """Close (the fingers take close_time_s; the grasp is decided when they finish) or open (releases)."""
        if closed:
            if self._grip_target < 1.0:
                self._grip_target = 1.0
                self._grip_check_pending = True
            return
        self._grip_target = 0.0
        self._grip_check_pending = False
        if self._held is not None:
            self._release()

    @property
    def gripper_closed(self) -> bool:
        """The fingers have finished closing (on an object or on nothing)."""
        return self._grip_target == 1.0 and self._grip_progress >= 1.0

    @property
    def gripper_state(self) -> str:
        """ "open", "closing", "closed" or "opening"."""
        if self._grip_target == 1.0:
            return "closed" if self._grip_progress >= 1.0 else "closing"
        return "open" if self._grip_progress <= 0.0 else "opening"

    def held_object(self) -> str | None:
        """The object welded to the gripper, if any."""
        return self._held

    def gripper_gap_m(self) -> float:
        """The gap between the fingers' inner faces (m), from their joints: what a servo gripper's position
        feedback reports. Closed on an object it is the object's width; closed on nothing, about 0."""
        qpos = self.data.qpos
        slide = [float(qpos[a]) for a in self._finger_qadr]
        return max(0.0, 2.0 * self.geometry.finger_open_y - slide[0] - slide[1])

    def slip(self) -> str | None:
        """Fault injection: the held object slips out of the gripper (falls). Returns its name."""
        name = self._held
        if name is None:
            return None
        self.data.eq_active[self._grip_eq[name]] = 0
        self._held = None
        self._released_at[name] = self.t
        return name

    def set_external_force(self, f_world: np.ndarray) -> None:
        """Fault injection: a force (N, world) on the drone's centre, e.g. a wind gust; zeros to stop."""
        self.data.xfrc_applied[self._drone_body, :3] = np.asarray(f_world, dtype=float)

    def person_holding(self) -> str | None:
        """The object the person took in a handover, if any."""
        return self._person_held[1] if self._person_held else None

    def _gripper_tick(self) -> None:
        step = self._control_dt / self.platform.gripper.close_time_s
        p = self._grip_progress
        if p < self._grip_target:
            p = min(p + step, self._grip_target)
        elif p > self._grip_target:
            p = max(p - step, self._grip_target)
        self._grip_progress = p
        travel = p * self.geometry.finger_travel
        for aid in self._finger_act:
            self.data.ctrl[aid] = travel
        if self._grip_check_pending and p >= 1.0:
            self._grip_check_pending = False
            self._try_grasp()

    def _capture_offset(self, name: str) -> np.ndarray:
        """Where the object is, for the capture zone, in the gripper frame (m).

        For a round object it is its centre. An object deeper (along the gripper's forward axis) than
        it is wide is held wherever the fingers close across it, short of its ends: its forward offset
        is measured to the nearest point of its core, the part at least half its width from either end.
        """
        self._sync()
        d = self.data
        R = d.site_xmat[self._grasp_site].reshape(3, 3)  # noqa: N806
        body = self._obj_body[name]
        offset = R.T @ (d.xpos[body] - d.site_xpos[self._grasp_site])
        half = self._obj_half_extents.get(name)
        if half is not None:
            R_go = R.T @ d.xmat[body].reshape(3, 3)  # noqa: N806
            depth = float(np.abs(R_go[0]) @ half)
            width = float(np.abs(R_go[1]) @ half)
            core = max(0.0, depth - width)
            offset[0] = math.copysign(max(0.0, abs(offset[0]) - core), offset[0])
        return offset

    def capture_zone_contains(self, name: str) -> bool:
        """Whether `name`'s centre is inside the gripper's capture zone right now (ground truth)."""
        return self.capture_margin_m(name) >= 0.0

    def capture_margin_m(self, name: str) -> float:
        """How far `name`'s centre is inside the capture zone (m): the distance to its nearest face,
        negative outside (ground truth; `capture_zone_contains` is this >= 0)."""
        zone = self.platform.gripper.capture_zone
        x, y, z = self._capture_offset(name)
        return float(min(x - zone.forward_m[0], zone.forward_m[1] - x, zone.lateral_m - abs(y),
                         zone.vertical_m - abs(z)))  # fmt: skip

    def _try_grasp(self) -> None:
        person_has = self.person_holding()
        best, best_dist = None, math.inf
        for name in self.object_names:
            if name not in self._graspable or name == person_has or not self.capture_zone_contains(name):
                continue
            dist = float(np.linalg.norm(self._capture_offset(name)))
            if dist < best_dist:
                best, best_dist = name, dist
        if best is not None:
            self._weld(self._grip_eq[best], self._palm_body, self._obj_body[best])
            self._held = best

    def _relative_pose(self, body1: int, body2: int) -> tuple[np.ndarray, np.ndarray]:
        """body2's position in body1's frame and its orientation relative to body1 (w, x, y, z)."""
        self._sync()
        d = self.data
        rel_pos = d.xmat[body1].reshape(3, 3).T @ (d.xpos[body2] - d.xpos[body1])
        q1_inv = np.empty(4)
        mujoco.mju_negQuat(q1_inv, d.xquat[body1])
        rel_quat = np.empty(4)
        mujoco.mju_mulQuat(rel_quat, q1_inv, d.xquat[body2])
        return rel_pos, rel_quat

    def _weld(self, eq_id: int, body1: int, body2: int) -> None:
        """Switch a weld on at the bodies' current relative pose (so nothing jumps)."""
        rel_pos, rel_quat = self._relative_pose(body1, body2)
        eq_data = self.model.eq_data[eq_id]
        eq_data[0:3] = 0.0  # the anchor: body2's origin
        eq_data[3:6] = rel_pos
        eq_data[6:10] = rel_quat
        eq_data[10] = 1.0  # torque scale
        self.data.eq_active[eq_id] = 1

    def _release(self) -> None:
        name = self._held
        assert name is not None
        self.data.eq_active[self._grip_eq[name]] = 0
        self._held = None
        self._released_at[name] = self.t
        self._sync()
        p_obj = self.data.xpos[self._obj_body[name]]
        best, best_dist = None, self.handover_reach_m
        for side, site in self._wrist_site.items():
            dist = float(np.linalg.norm(self.data.site_xpos[site] - p_obj))
            if dist <= best_dist:
                best, best_dist = side, dist
        if best is not None and self._person_held is None:
            self._weld(self._hand_eq[(best, name)], self._hand_body[best], self._obj_body[name])
            self._person_held = (best, name)

    # --- objects ---------------------------------------------------------------------------------------

    def object_position(self, name: str) -> np.ndarray:
        """Ground-truth centre of `name` (m, world)."""
        qa = self._obj_qadr[name]
        return self.data.qpos[qa : qa + 3].copy()

    def place_object(self, name: str, p_world: np.ndarray, yaw_rad: float = 0.0) -> None:
        """Move `name` to `p_world` at rest (tests and set-ups)."""
        qa, va = self._obj_qadr[name], self._obj_vadr[name]
        self.data.qpos[qa : qa + 3] = p_world
        self.data.qpos[qa + 3 : qa + 7] = [math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad)]
        self.data.qvel[va : va + 6] = 0.0
        self._kinematics_current = False

    # --- person ----------------------------------------------------------------------------------------

    def person_position(self) -> np.ndarray:
        """(2,) xy of the person's body axis (m, world)."""
        return self.data.mocap_pos[self._person_mocap, :2].copy()

    def person_yaw(self) -> float:
        """The direction the person faces (rad, world); their front is (cos, sin) of it."""
        w, x, y, z = self.data.mocap_quat[self._person_mocap]
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    def person_keypoints_world(self) -> np.ndarray:
        """(33, 3) keypoints in MediaPipe order (types.POSE_LANDMARKS), the person's own left and right."""
        self._sync()
        return self.data.site_xpos[self._kp_sites].copy()

    def person_wrist(self, side: str) -> np.ndarray:
        """World position of the "l" or "r" wrist."""
        self._sync()
        return self.data.site_xpos[self._wrist_site[side]].copy()

    def move_person(self, xy: np.ndarray | tuple[float, float], yaw: float | None = None) -> None:
        """Teleport the person's axis to `xy` (and heading `yaw`, rad): fault injection, stepping closer."""
        self.data.mocap_pos[self._person_mocap, :2] = xy
        if yaw is not None:
            self.data.mocap_quat[self._person_mocap] = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
        self._kinematics_current = False

    # --- the bystander (a second person; only in a scene built with `bystander=True`) -------------------

    @property
    def has_bystander(self) -> bool:
        return self._bystander_mocap is not None

    def bystander_position(self) -> np.ndarray | None:
        """(2,) xy of the bystander's body axis (m, world), None without one."""
        i = self._bystander_mocap
        return None if i is None else self.data.mocap_pos[i, :2].copy()

    def move_bystander(self, xy: np.ndarray | tuple[float, float], yaw: float | None = None) -> None:
        """Put the bystander's axis at `xy` (facing `yaw`, rad): the fault that walks them in."""
        i = self._bystander_mocap
        assert i is not None, "this scene has no bystander"
        self.data.mocap_pos[i, :2] = xy
        if yaw is not None:
            self.data.mocap_quat[i] = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
        self._kinematics_current = False

    def people_positions(self) -> list[np.ndarray]:
        """Every person's (2,) xy: the person first, then the bystander when there is one."""
        bystander = self.bystander_position()
        return [self.person_position()] + ([] if bystander is None else [bystander])

    def people_keypoints_world(self) -> np.ndarray:
        """(people, 33, 3) keypoints of every person in the room, the person who asks first: a bystander
        waiting outside is behind a wall (the sim's pose estimator cannot tell that where the depth reads
        nothing, and would see them through it)."""
        self._sync()
        sites = [self._kp_sites]
        where = self.bystander_position()
        if where is not None and np.all(np.abs(where) < 0.5 * np.asarray(self.world.room.size_m)):
            sites.append(self._bystander_kp_sites)
        return np.stack([self.data.site_xpos[ids] for ids in sites])

    def person_raise_hand(self, target_p_world: np.ndarray) -> str:
        """The person reaches for `target_p_world` with the hand whose shoulder is nearer (ties: right).

        The arm (and, if needed, a forward lean) moves over about a second; call again as the target
        moves. Returns the side used, "l" or "r".
        """
        target = np.asarray(target_p_world, dtype=float)
        if self._reach_side is None:
            self._sync()
            dl = np.linalg.norm(self.data.site_xpos[self._shoulder_site["l"]] - target)
            dr = np.linalg.norm(self.data.site_xpos[self._shoulder_site["r"]] - target)
            self._reach_side = "l" if dl < dr else "r"
        self._reach_target = target.copy()
        return self._reach_side

    def person_lower_hand(self) -> None:
        """Back to the rest pose (over about a second); an object the person holds stays in their hand."""
        self._reach_side = None
        self._reach_target = None

    def _person_targets(self) -> list[float]:
        goal = list(self._person_rest)
        if self._reach_side is None or self._reach_target is None:
            return goal
        xy = self.data.mocap_pos[self._person_mocap]
        yaw = self.person_yaw()
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = self._reach_target[0] - xy[0], self._reach_target[1] - xy[1]
        local = np.array([c * dx + s * dy, -s * dx + c * dy, self._reach_target[2] - xy[2]])
        lean, abd, flex, elbow = arm_ik(self.person_geometry, self._reach_side, local)
        goal[0] = lean
        offset = 1 if self._reach_side == "l" else 4
        goal[offset : offset + 3] = [abd, flex, elbow]
        return goal

    def _person_tick(self) -> None:
        goal = self._person_targets()
        dt = self._control_dt
        for i, (aid, g) in enumerate(zip(self._person_act, goal, strict=True)):
            limit = (_LEAN_SPEED_RAD_S if i == 0 else _ARM_SPEED_RAD_S) * dt
            value = self._person_ctrl[i] + min(max(g - self._person_ctrl[i], -limit), limit)
            self._person_ctrl[i] = value
            self.data.ctrl[aid] = value

    def _set_person_joints_to_ctrl(self) -> None:
        m, d = self.model, self.data
        for aid, value in zip(self._person_act, self._person_ctrl, strict=True):
            jid = int(m.actuator_trnid[aid, 0])
            d.qpos[m.jnt_qposadr[jid]] = value

    # --- collisions ------------------------------------------------------------------------------------

    @property
    def collisions(self) -> list[CollisionEvent]:
        """Every collision so far, in time order (a copy)."""
        return list(self._collisions)

    def _scan_contacts(self) -> None:
        d = self.data
        n = d.ncon
        seen: set[tuple[int, str]] = set()
        if n:
            geoms = d.contact.geom[:n]
            parts = self._geom_part[geoms]
            mine = (parts[:, 0] >= 0) != (parts[:, 1] >= 0)
            for i in np.flatnonzero(mine):
                g1, g2 = int(geoms[i, 0]), int(geoms[i, 1])
                p1, p2 = int(parts[i, 0]), int(parts[i, 1])
                part, other = (p1, g2) if p1 >= 0 else (p2, g1)
                seen.add((part, self._geom_label[other]))
        self._floor_contact = any(label == "floor" for _, label in seen)
        # Standing on its legs on anything (the table too): an autopilot's land detector reads thrust and
        # stillness, not what is underneath (ArduCopter: motors at their lower limit, not moving, for 1 s).
        self._leg_support = self._floor_contact or any(
            part in self._leg_parts and label not in (_PERSON_HAND, "person", "wall") for part, label in seen
        )
        step = self._step
        active = self._active_contacts
        for pair in sorted(seen - active.keys()):
            if not self._exempt(*pair):
                qv = d.qvel[self._vadr : self._vadr + 3]
                self._collisions.append(
                    CollisionEvent(
                        t=self.t,
                        drone_part=self._part_names[pair[0]],
                        other="person" if pair[1] == _PERSON_HAND else pair[1],
                        speed_m_s=float(np.linalg.norm(qv)),
                    )
                )
        for pair in seen:
            active[pair] = step
        stale = step - int(round(_CONTACT_DEBOUNCE_S / self._dt))
        for pair in [p for p, last in active.items() if last < stale]:
            del active[pair]

    def _exempt(self, part: int, other: str) -> bool:
        """Contacts that are part of normal operation, not collisions (see the module docstring)."""
        if other == "floor":
            vz = float(self.data.qvel[self._vadr + 2])
            v = float(np.linalg.norm(self.data.qvel[self._vadr : self._vadr + 3]))
            return part in self._leg_parts and abs(vz) < self.hard_landing_m_s and v < self.hard_landing_m_s
        if other == _PERSON_HAND:
            # The hand meeting the gripper is the handover itself, while the person reaches or holds.
            return part in self._gripper_parts and (
                self._reach_side is not None or self._person_held is not None
            )
        if part in self._gripper_parts and other in self._obj_body:
            if other == self._held or self.t - self._released_at.get(other, -math.inf) < _RELEASE_GRACE_S:
                return True
            zone = self.platform.gripper.capture_zone
            x, y, z = self._capture_offset(other)
            margin = _CAPTURE_CONTACT_MARGIN_M
            return (
                zone.forward_m[0] - margin <= x <= zone.forward_m[1] + margin
                and abs(y) <= zone.lateral_m + margin
                and abs(z) <= zone.vertical_m + margin
            )
        return False
