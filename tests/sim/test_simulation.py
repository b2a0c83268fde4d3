"""The MuJoCo world: flight control, camera, grasping, collisions, the person, determinism.

Every test builds a real Simulation of config/worlds/lab.yaml and flies it for a few sim seconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dronevla_cli.config import PlatformConfig, WorldSpec, load_yaml_model
from dronevla_cli.geometry import camera_mount_transform, transform_from_pose
from dronevla_cli.resources import CONFIG_DIR, MISSIONS_DIR
from dronevla_cli.sim.simulation import Simulation
from dronevla_cli.types import LANDMARK_INDEX, Setpoint

PLATFORM = PlatformConfig()


@pytest.fixture(scope="module")
def world() -> WorldSpec:
    return load_yaml_model(CONFIG_DIR / "worlds" / "lab.yaml", WorldSpec)


@pytest.fixture
def sim(world):
    with Simulation(PLATFORM, world, seed=3) as s:
        yield s


def hold(sim: Simulation, p, yaw: float = 0.0) -> None:
    sim.set_position_setpoint(Setpoint(p_world=np.asarray(p, dtype=float), yaw_rad=yaw))


def fly(sim: Simulation, duration_s: float, dt: float = 0.02) -> list:
    """Advance `duration_s` at the control rate; the drone states on the way."""
    states = []
    t_end = sim.t + duration_s
    while sim.t < t_end - 1e-9:
        sim.advance_to(sim.t + dt)
        states.append(sim.drone_state())
    return states


def grasp_pose(sim: Simulation, name: str, forward_offset_m: float = 0.0) -> tuple[np.ndarray, float]:
    """The drone position (and yaw) that puts the grasp point `forward_offset_m` beyond `name`'s centre."""
    yaw = sim.layout.object(name).approach_yaw_rad
    gx, gy, gz = PLATFORM.gripper.offset_m
    gx -= forward_offset_m
    c, s = math.cos(yaw), math.sin(yaw)
    return sim.object_position(name) - np.array([c * gx - s * gy, s * gx + c * gy, gz]), yaw


def tilt_rad(q: np.ndarray) -> float:
    w, x, y, z = q
    return math.acos(min(1.0, 1.0 - 2.0 * (x * x + y * y)))


# --- flight ---------------------------------------------------------------------------------------------


def test_takeoff_and_hover_holds_within_1cm(sim):
    hx, hy = sim.layout.home_m
    assert sim.drone_state().landed
    sim.motors_enabled = True
    target = np.array([hx, hy, 1.5])
    hold(sim, target, sim.layout.home_yaw_rad)
    fly(sim, 5.0)
    errors = [np.linalg.norm(s.p_world - target) for s in fly(sim, 2.0)]
    assert max(errors) < 0.01
    assert not sim.collisions


def test_the_drone_state_is_computed_once_a_physics_step_and_never_goes_stale(sim):
    first = sim.drone_state()
    assert sim.drone_state() is first  # shared until the next step: read-only, so no caller can change it
    with pytest.raises(ValueError, match="read-only"):
        first.p_world[0] = 1.0
    sim.motors_enabled = True
    sim.advance_to(sim.t + sim.physics_dt)
    after = sim.drone_state()
    assert after is not first and after.t == pytest.approx(first.t + sim.physics_dt)
    assert np.array_equal(after.v_world, sim.data.qvel[sim._vadr : sim._vadr + 3])
    sim.teleport_drone(np.array([0.5, 0.5, 1.0]), 0.3)  # a teleport at the same time is seen at once
    moved = sim.drone_state()
    assert np.array_equal(moved.p_world, [0.5, 0.5, 1.0]) and moved.yaw_rad == pytest.approx(0.3)


def test_step_of_2m_settles_and_tilts(sim):
    start = np.array([-1.0, -1.5, 1.5])
    sim.teleport_drone(start)
    fly(sim, 0.5)
    goal = start + [2.0, 0.0, 0.0]
    hold(sim, goal)
    states = fly(sim, 5.0)
    overshoot = max(s.p_world[0] for s in states) - goal[0]
    assert overshoot < 0.05
    assert np.linalg.norm(states[-1].p_world - goal) < 0.02
    assert np.linalg.norm(states[-1].v_world) < 0.05
    # It tilts to accelerate, pitching nose down (+pitch in FLU) towards +x, within the tilt limit.
    tilts = [tilt_rad(s.q_world_body) for s in states]
    assert math.radians(10) < max(tilts) <= math.radians(PLATFORM.vehicle.max_tilt_deg + 3)
    first = states[5].q_world_body
    assert 2.0 * (first[0] * first[2] - first[3] * first[1]) > 0.1  # sin(pitch) while speeding up
    assert max(np.linalg.norm(s.v_world) for s in states) <= PLATFORM.vehicle.max_speed_m_s + 0.1


def test_turns_to_a_heading_and_at_a_yaw_rate(sim):
    p = np.array([0.0, -2.0, 1.5])
    sim.teleport_drone(p, 0.0)
    hold(sim, p, 3.0)  # nearly about-turn: the short way round, through +pi
    fly(sim, 4.0)
    state = sim.drone_state()
    assert abs(math.remainder(state.yaw_rad - 3.0, math.tau)) < 0.02
    assert np.linalg.norm(state.p_world - p) < 0.02
    sim.set_velocity_setpoint(np.zeros(3), 0.5)
    yaw0 = state.yaw_rad
    fly(sim, 2.0)
    assert math.remainder(sim.drone_state().yaw_rad - yaw0, math.tau) == pytest.approx(1.0, abs=0.1)


def speed_profile(t: float, length: float, speed: float, accel: float | None) -> tuple[float, float]:
    """Distance and speed along a straight leg at time t: an abrupt start and stop, or a trapezoid."""
    if accel is None:
        return (speed * t, speed) if speed * t < length else (length, 0.0)
    ta = speed / accel
    da = 0.5 * accel * ta * ta
    tc = (length - 2 * da) / speed
    if t < ta:
        return 0.5 * accel * t * t, accel * t
    if t < ta + tc:
        return da + speed * (t - ta), speed
    if t < 2 * ta + tc:
        r = 2 * ta + tc - t
        return length - 0.5 * accel * r * r, accel * r
    return length, 0.0


@pytest.mark.parametrize(("accel", "max_error_m"), [(None, 0.164), (1.0, 0.05)])
def test_straight_line_tracking_with_feed_forward(sim, accel, max_error_m):
    start = np.array([-1.5, -1.8, 1.3])
    direction = np.array([3.0, 2.0, 0.0]) / math.hypot(3.0, 2.0)
    speed, length = 0.6, 2.4
    yaw = math.atan2(direction[1], direction[0])
    sim.teleport_drone(start, yaw)
    fly(sim, 0.5)
    t0 = sim.t
    cross, error = [], []
    while sim.t < t0 + length / speed + 1.5:
        s_along, v = speed_profile(sim.t - t0, length, speed, accel)
        sp = start + direction * s_along
        sim.set_position_setpoint(Setpoint(p_world=sp, yaw_rad=yaw, v_world=direction * v))
        sim.advance_to(sim.t + 0.02)
        p = sim.drone_state().p_world - start
        cross.append(np.linalg.norm(p - direction * (p @ direction)))
        error.append(np.linalg.norm(sim.drone_state().p_world - sp))
    assert max(cross) < 0.05
    # Against the moving setpoint itself: within the paper's transit figures (max 0.164, mean 0.070,
    # RMSE 0.084 m) even with a sudden start and stop at 0.6 m/s; well within with a 1 m/s^2 trapezoid.
    err = np.array(error)
    assert err.max() < max_error_m and err.mean() < 0.070 and math.sqrt((err**2).mean()) < 0.084


def test_physics_rate_must_divide_by_control_rate(world):
    # The config validator already refuses it; the simulation checks it too for hand-built configs.
    bad = PLATFORM.model_copy(update={"rates": PLATFORM.rates.model_copy(update={"physics_hz": 510.0})})
    with pytest.raises(ValueError, match="whole multiple"):
        Simulation(bad, world, seed=0)


def test_a_mission_sets_the_handover_rules(world):
    from dronevla_cli.config import load_mission

    mission = load_mission(MISSIONS_DIR / "fetch_and_handover.yaml")
    with Simulation(PLATFORM, world, seed=3, mission=mission) as s:
        assert s.handover_reach_m == mission.handover.release_reach_m
        hx, hy = s.layout.person_front_xy(mission.safety.clearance_m + 0.3)
        assert abs(hx) <= 0.5 * world.room.size_m[0] - mission.safety.geofence_margin_m


def test_battery_drains_with_thrust_and_can_be_set(sim):
    sim.teleport_drone(np.array([0.0, -2.0, 1.5]))
    fly(sim, 6.0)
    expected = 1.0 - 6.0 / PLATFORM.vehicle.battery.endurance_s
    assert sim.battery_frac == pytest.approx(expected, abs=0.002)
    sim.set_battery_frac(0.2)
    assert sim.battery_frac == 0.2


# --- camera ---------------------------------------------------------------------------------------------


def survey(sim: Simulation) -> None:
    """Hover south of the table, facing it, where the camera sees the objects."""
    sim.teleport_drone(np.array([0.0, -1.6, 1.25]), math.pi / 2)
    fly(sim, 0.3)


def project(frame, p_world: np.ndarray) -> tuple[float, float, float]:
    T_cam_world = np.linalg.inv(frame.T_world_cam)  # noqa: N806
    x, y, z = T_cam_world[:3, :3] @ p_world + T_cam_world[:3, 3]
    k = frame.intrinsics
    return k.fx * x / z + k.cx, k.fy * y / z + k.cy, z


def test_frame_from_a_survey_pose_sees_the_table_objects(sim, renderer):
    survey(sim)
    frame = sim.render()
    k = frame.intrinsics
    assert frame.rgb.shape == (k.height, k.width, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth_m.shape == (k.height, k.width) and frame.depth_m.dtype == np.float32
    assert frame.segmentation.shape == (k.height, k.width) and frame.segmentation.dtype == np.int32
    assert [o.name for o in frame.objects] == list(sim.object_names)
    assert k.fx == pytest.approx(0.5 * k.height / math.tan(math.radians(PLATFORM.camera.fovy_deg) / 2))
    assert (k.cx, k.cy) == ((k.width - 1) / 2, (k.height - 1) / 2)
    seen = set(np.unique(frame.segmentation[frame.segmentation >= 0]).tolist())
    assert len(seen) >= 8
    assert frame.t == sim.t
    # The camera is the body's, pitched down: its optical axis points north and below the horizon.
    axis = frame.T_world_cam[:3, 2]
    assert axis[1] > 0.9 and axis[2] < -0.1
    # ... exactly where geometry.camera_mount_transform puts it on the body.
    state = sim.drone_state()
    mount = PLATFORM.camera.mount
    T_world_body = transform_from_pose(state.p_world, state.q_world_body)  # noqa: N806
    T_body_cam = camera_mount_transform(mount.offset_m, math.radians(mount.pitch_down_deg))  # noqa: N806
    assert np.allclose(frame.T_world_cam, T_world_body @ T_body_cam, atol=1e-6)


def test_a_known_point_projects_where_segmentation_shows_it(sim, renderer):
    survey(sim)
    ball = sim.object_names.index("tennis_ball")
    radius = sim.world.objects[ball].size_m[0]
    sim.place_object("tennis_ball", np.array([0.05, 0.2, sim.world.table.height_m + radius]))
    fly(sim, 0.2)
    frame = sim.render()
    u, v, _ = project(frame, sim.object_position("tennis_ball"))
    assert frame.segmentation[round(v), round(u)] == ball
    rows, cols = np.nonzero(frame.segmentation == ball)
    assert len(rows) > 30
    # The ball's silhouette is centred on its projected centre (x right, y down, cx/cy at the centre).
    assert abs(cols.mean() - u) < 1.0 and abs(rows.mean() - v) < 1.0


def test_depth_is_the_distance_along_the_optical_axis(sim, renderer):
    import mujoco

    survey(sim)
    frame = sim.render()
    T = frame.T_world_cam  # noqa: N806
    k = frame.intrinsics
    checked = 0
    for name in ("red_cup", "green_cup", "blue_cup", "yellow_cup", "white_mug", "water_bottle"):
        i = sim.object_names.index(name)
        rows, cols = np.nonzero(frame.segmentation == i)
        if len(rows) < 20:
            continue
        v, u = int(np.median(rows)), int(np.median(cols))
        ray_cam = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
        ray = T[:3, :3] @ ray_cam
        geom = np.zeros(1, dtype=np.int32)
        dist = mujoco.mj_ray(sim.model, sim.data, T[:3, 3], ray / np.linalg.norm(ray), None, 1, -1, geom)
        true_z = dist / np.linalg.norm(ray_cam)  # along the optical axis
        sigma = PLATFORM.realism.active()[1].depth.sigma_m(true_z)
        assert frame.depth_m[v, u] == pytest.approx(true_z, abs=4 * sigma + 0.001)
        checked += 1
    assert checked >= 3
    # A wall straight ahead: z-depth is constant along an image row (a ray length would grow to the sides).
    sim.teleport_drone(np.array([0.0, 1.5, 1.5]), math.pi / 2)
    fly(sim, 0.2)
    row = sim.render().depth_m[10]
    assert np.all(row > 0)
    middle = row[150:170].mean()
    assert abs(row[:20].mean() - middle) < 0.01 and abs(row[-20:].mean() - middle) < 0.01


def test_person_mask_and_keypoints_line_up(sim, renderer):
    px, py = sim.person_position()
    yaw = sim.person_yaw()
    # Stand 2.5 m in front of the person, facing them.
    p = np.array([px + 2.5 * math.cos(yaw), py + 2.5 * math.sin(yaw), 1.4])
    sim.teleport_drone(p, yaw + math.pi)
    fly(sim, 0.2)
    frame = sim.render()
    assert frame.person_mask.sum() > 500
    u, v, z = project(frame, sim.person_keypoints_world()[LANDMARK_INDEX["left_shoulder"]])
    assert z > 0 and frame.person_mask[round(v), round(u)]
    # Facing the person, their left shoulder appears on the right of the image.
    u_right, _, _ = project(frame, sim.person_keypoints_world()[LANDMARK_INDEX["right_shoulder"]])
    assert u > u_right


# --- grasping ---------------------------------------------------------------------------------------------


def test_grasp_succeeds_in_the_capture_zone_and_lifts_the_cup(sim):
    p, yaw = grasp_pose(sim, "red_cup")
    sim.teleport_drone(p, yaw)
    fly(sim, 1.0)
    assert sim.capture_zone_contains("red_cup")
    cup0 = sim.object_position("red_cup")
    sim.set_gripper(True)
    assert sim.gripper_state == "closing" and sim.held_object() is None
    fly(sim, PLATFORM.gripper.close_time_s + 0.1)
    assert sim.gripper_closed and sim.held_object() == "red_cup"
    hold(sim, p + [0.0, 0.0, 0.3], yaw)
    fly(sim, 3.0)
    lifted = sim.object_position("red_cup") - cup0
    assert lifted[2] == pytest.approx(0.3, abs=0.02)
    assert abs(lifted[0]) < 0.02 and abs(lifted[1]) < 0.02
    assert not sim.collisions


def test_grasp_closed_5cm_off_misses(sim):
    p, yaw = grasp_pose(sim, "red_cup", forward_offset_m=0.05)
    sim.teleport_drone(p, yaw)
    fly(sim, 1.0)
    assert not sim.capture_zone_contains("red_cup")
    sim.set_gripper(True)
    fly(sim, PLATFORM.gripper.close_time_s + 0.1)
    assert sim.gripper_closed and sim.held_object() is None
    cup0 = sim.object_position("red_cup")
    hold(sim, p + [0.0, 0.0, 0.3], yaw)
    fly(sim, 2.0)
    assert abs(sim.object_position("red_cup")[2] - cup0[2]) < 0.005


def test_open_releases_and_a_near_wrist_takes_the_object(sim):
    p, yaw = grasp_pose(sim, "red_cup")
    sim.teleport_drone(p, yaw)
    fly(sim, 0.5)
    sim.set_gripper(True)
    fly(sim, 0.6)
    assert sim.held_object() == "red_cup"
    # Carry it to 0.7 m in front of the person, facing them, the gripper at chest height.
    px, py = sim.person_position()
    face = sim.person_yaw()
    hand_over = np.array([px + 0.7 * math.cos(face), py + 0.7 * math.sin(face), 1.15])
    sim.teleport_drone(hand_over, face + math.pi)
    fly(sim, 0.5)
    side = sim.person_raise_hand(sim.object_position("red_cup"))
    fly(sim, 1.5)
    assert np.linalg.norm(sim.person_wrist(side) - sim.object_position("red_cup")) < sim.handover_reach_m
    sim.set_gripper(False)
    assert sim.held_object() is None and sim.person_holding() == "red_cup"
    z0 = sim.object_position("red_cup")[2]
    fly(sim, 1.0)
    assert abs(sim.object_position("red_cup")[2] - z0) < 0.05  # in the hand, not on the floor
    assert not [c for c in sim.collisions if c.other == "person"]


# --- collisions -------------------------------------------------------------------------------------------


def test_flying_into_the_table_is_one_collision(sim):
    table = sim.world.table
    south = table.center_m[1] - 0.5 * table.size_m[1]
    sim.teleport_drone(np.array([0.0, south - 0.6, table.height_m - 0.02]), math.pi / 2)
    fly(sim, 0.3)
    hold(sim, [0.0, table.center_m[1], table.height_m - 0.02], math.pi / 2)
    fly(sim, 2.0)
    hits = [c for c in sim.collisions if c.other == "table"]
    assert hits
    parts = [c.drone_part for c in hits]
    # Pressed into the table for 2 s (hundreds of physics steps in contact), each part is counted once
    # per onset: once, or twice when it bounced off and hit again.
    assert all(parts.count(p) <= 2 for p in set(parts))
    assert len(parts) < 2 * len(set(parts)) + 1


def test_landing_is_not_a_collision(sim):
    sim.teleport_drone(np.array([-1.0, -2.0, 0.6]))
    fly(sim, 0.3)
    t0 = sim.t
    while sim.t < t0 + 3.0:
        z = max(0.6 - 0.3 * (sim.t - t0), 0.0)
        sim.set_position_setpoint(Setpoint(np.array([-1.0, -2.0, z]), 0.0, np.array([0.0, 0.0, -0.3])))
        sim.advance_to(sim.t + 0.02)
    assert sim.drone_state().landed
    assert not sim.collisions



def test_standing_on_the_table_reads_as_landed(sim):
    """An autopilot's land detector reads stillness, not what is underneath: a drone put down on the table
    (seed 142 of `eval --faults all`) must read landed, or LAND never disarms it."""
    table = sim.world.table
    corner = np.array(table.center_m[:2]) - 0.5 * np.array(table.size_m[:2]) + 0.25  # between the objects
    sim.teleport_drone(np.array([corner[0], corner[1], table.height_m - sim.geometry.leg_bottom_z + 0.05]),
                       armed=False)  # fmt: skip
    fly(sim, 1.0)
    s = sim.drone_state()
    assert s.landed and not s.floor_contact
    assert s.p_world[2] > table.height_m  # on the table, not fallen through it


def test_person_keypoints_sides_and_reach(sim):
    kp = sim.person_keypoints_world()
    assert kp.shape == (33, 3)
    p, yaw = sim.person_position(), sim.person_yaw()
    left = np.array([-math.sin(yaw), math.cos(yaw)])
    front = np.array([math.cos(yaw), math.sin(yaw)])
    assert (kp[LANDMARK_INDEX["left_shoulder"], :2] - p) @ left > 0.1
    assert (kp[LANDMARK_INDEX["right_shoulder"], :2] - p) @ left < -0.1
    assert (kp[LANDMARK_INDEX["left_hip"], :2] - p) @ left > 0.0
    assert (kp[LANDMARK_INDEX["nose"], :2] - p) @ front > 0.05
    assert (
        kp[LANDMARK_INDEX["nose"], 2]
        > kp[LANDMARK_INDEX["left_shoulder"], 2]
        > kp[LANDMARK_INDEX["left_hip"], 2]
    )

    target = np.array([*(p + 0.45 * front - 0.1 * left), 1.1])  # in front, a little to their right
    side = sim.person_raise_hand(target)
    assert side == "r"
    d0 = np.linalg.norm(sim.person_wrist(side) - target)
    fly(sim, 0.3)
    d_mid = np.linalg.norm(sim.person_wrist(side) - target)
    fly(sim, 1.2)
    d_end = np.linalg.norm(sim.person_wrist(side) - target)
    assert d0 > d_mid > d_end  # it moves over time, not at once
    assert d_end < 0.1
    sim.person_lower_hand()
    fly(sim, 1.5)
    assert np.linalg.norm(sim.person_wrist(side) - target) > 0.3


def test_move_person(sim):
    kp0 = sim.person_keypoints_world()
    p0 = sim.person_position()
    sim.move_person(p0 + [0.5, 0.0], yaw=0.3)
    assert sim.person_position() == pytest.approx(p0 + [0.5, 0.0])
    assert sim.person_yaw() == pytest.approx(0.3)
    assert not np.allclose(sim.person_keypoints_world(), kp0)


# --- determinism ------------------------------------------------------------------------------------------


def scripted_run(world: WorldSpec, seed: int) -> tuple[np.ndarray, list]:
    sim = Simulation(PLATFORM, world, seed=seed)
    hx, hy = sim.layout.home_m
    sim.motors_enabled = True
    qpos = []
    for k in range(100):
        if k == 0:
            hold(sim, [hx, hy, 1.0], 0.5)
        if k == 50:
            sim.set_velocity_setpoint(np.array([0.3, 0.2, 0.0]), 0.4)
            sim.set_gripper(True)
            sim.person_raise_hand(np.array([0.0, 0.0, 1.2]))
        sim.advance_to(0.02 * (k + 1))
        qpos.append(sim.data.qpos.copy())
    return np.array(qpos), sim.collisions


def test_seeded_runs_are_identical_step_for_step(world):
    a, ca = scripted_run(world, 21)
    b, cb = scripted_run(world, 21)
    assert np.array_equal(a, b) and ca == cb
    c, _ = scripted_run(world, 22)
    assert not np.array_equal(a, c)
