"""SimVehicle: the Vehicle interface on the MuJoCo simulation, its autopilot modes and fault injection."""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.clock import Clock, SimClock, WallClock
from dronevla_cli.config import PlatformConfig, WorldSpec, load_yaml_model
from dronevla_cli.resources import CONFIG_DIR
from dronevla_cli.sim.simulation import Simulation
from dronevla_cli.types import GripperCommand
from dronevla_cli.vehicle.base import Geofence, Vehicle, VehicleError
from dronevla_cli.vehicle.sim_vehicle import SimVehicle

FENCE = (-2.6, 2.6, -2.6, 2.6, 2.6)


@pytest.fixture(scope="module")
def world() -> WorldSpec:
    return load_yaml_model(CONFIG_DIR / "worlds" / "lab.yaml", WorldSpec)


@pytest.fixture
def sim(world):
    with Simulation(PlatformConfig(), world, seed=5) as s:
        yield s


@pytest.fixture
def vehicle(sim):
    with SimVehicle(sim, geofence=FENCE) as v:
        yield v


def wait(clock: Clock, until, timeout_s: float) -> bool:
    t_end = clock.now() + timeout_s
    while clock.now() < t_end:
        if until():
            return True
        clock.sleep_until(clock.now() + 0.02)
    return until()


def airborne(vehicle: Vehicle, clock: Clock, alt_m: float = 1.5) -> None:
    vehicle.arm()
    vehicle.takeoff(alt_m)
    assert wait(clock, lambda: vehicle.telemetry().p_world[2] > alt_m - 0.03, timeout_s=10.0)
    clock.sleep_until(clock.now() + 1.0)


def test_is_a_vehicle_and_a_context_manager(sim):
    v = SimVehicle(sim)
    assert isinstance(v, Vehicle) and not v.is_connected
    with v:
        assert v.is_connected
    assert not v.is_connected
    assert v.geofence == Geofence(-2.6, 2.6, -2.6, 2.6, 2.5)  # the room less 0.4 m, 0.5 m under the ceiling
    with pytest.raises(VehicleError, match="not connected"):
        v.arm()


def test_arm_and_takeoff(sim, vehicle):
    clock = SimClock(sim)
    tel = vehicle.telemetry()
    assert tel.landed and not tel.armed and tel.mode == "GUIDED" and tel.link_age_s == 0.0
    with pytest.raises(VehicleError) as err:
        vehicle.takeoff(1.5)
    assert err.value.result == "denied" and err.value.where == "takeoff()"
    vehicle.arm()
    vehicle.takeoff(1.5)
    assert vehicle.telemetry().mode == "TAKEOFF"
    ignored = vehicle.set_position_target(vehicle.telemetry().p_world, 0.0)  # a hold on the ground
    assert not ignored.accepted
    assert wait(clock, lambda: vehicle.telemetry().mode == "GUIDED", timeout_s=10.0)
    clock.sleep_until(clock.now() + 1.0)
    tel = vehicle.telemetry()
    assert tel.armed and not tel.landed
    assert np.linalg.norm(tel.p_world - [*sim.layout.home_m, 1.5]) < 0.05
    with pytest.raises(VehicleError, match="in flight"):
        vehicle.disarm()


def test_position_targets_are_clamped_into_the_geofence(sim, vehicle):
    clock = SimClock(sim)
    airborne(vehicle, clock)
    inside = vehicle.set_position_target(np.array([-1.0, -1.0, 1.5]), 0.0)
    assert not inside.clamped and inside.accepted
    assert np.array_equal(inside.setpoint.p_world, [-1.0, -1.0, 1.5])

    sent = vehicle.set_position_target(np.array([9.0, -1.0, 5.0]), 0.0, v_world=np.array([0.5, 0.0, 0.5]))
    assert sent.clamped
    assert np.array_equal(sent.setpoint.p_world, [2.6, -1.0, 2.6])
    assert np.array_equal(sent.setpoint.v_world, [0.0, 0.0, 0.0])  # no feed-forward through the fence
    low = vehicle.set_position_target(np.array([0.0, 0.0, 0.0]), 0.0)
    assert low.clamped and low.setpoint.p_world[2] == pytest.approx(0.2)

    vehicle.set_position_target(np.array([9.0, -1.0, 1.5]), 0.0)
    clock.sleep_until(clock.now() + 8.0)
    assert vehicle.geofence.contains(vehicle.telemetry().p_world)
    assert vehicle.telemetry().p_world[0] == pytest.approx(2.6, abs=0.05)
    v = vehicle.set_velocity_target(np.array([1.0, 0.2, 0.0]), 0.0)
    assert v.clamped and v.v_world[0] == 0.0 and v.v_world[1] == pytest.approx(0.2)


def test_land_descends_and_disarms(sim, vehicle):
    clock = SimClock(sim)
    airborne(vehicle, clock)
    vehicle.land()
    assert vehicle.telemetry().mode == "LAND"
    assert not vehicle.set_position_target(np.array([0.0, 0.0, 1.5]), 0.0).accepted  # LAND ignores targets
    assert wait(clock, lambda: not vehicle.telemetry().armed, timeout_s=10.0)
    tel = vehicle.telemetry()
    assert tel.landed and tel.mode == "LAND"
    assert np.linalg.norm(tel.p_world[:2] - sim.layout.home_m) < 0.1
    assert not sim.collisions


def test_return_home_flies_back_and_lands(sim, vehicle):
    clock = SimClock(sim)
    airborne(vehicle, clock, 1.2)
    vehicle.set_position_target(np.array([-0.8, -2.2, 1.2]), 0.0)
    clock.sleep_until(clock.now() + 3.0)
    vehicle.return_home()
    assert vehicle.telemetry().mode == "RTL" and vehicle.takeover_mode is None  # asked for: ours
    assert wait(clock, lambda: not vehicle.telemetry().armed, timeout_s=15.0)
    tel = vehicle.telemetry()
    assert np.linalg.norm(tel.p_world[:2] - sim.layout.home_m) < 0.1 and tel.landed


def test_link_loss_window(sim, vehicle):
    clock = SimClock(sim)
    airborne(vehicle, clock)
    t0 = clock.now()
    vehicle.inject_link_loss(t0 + 0.2, 2.0)
    here = vehicle.telemetry().p_world.copy()
    clock.sleep_until(t0 + 0.5)
    ages = []
    while clock.now() < t0 + 1.9:
        vehicle.set_position_target(here + [1.0, 0.0, 0.0], 0.0)  # never arrives
        ages.append(vehicle.telemetry().link_age_s)
        clock.sleep_until(clock.now() + 0.1)
    assert ages[0] > 0.25 and np.all(np.diff(ages) > 0)
    with pytest.raises(VehicleError) as err:
        vehicle.land()
    assert err.value.result == "timeout"
    # The autopilot held its position (after its offboard timeout) instead of following.
    assert np.linalg.norm(sim.drone_state().p_world - here) < 0.05
    clock.sleep_until(t0 + 2.3)
    tel = vehicle.telemetry()
    assert tel.link_age_s == 0.0 and tel.mode == "HOLD"
    vehicle.set_position_target(here + [1.0, 0.0, 0.0], 0.0)
    assert vehicle.telemetry().mode == "GUIDED"
    clock.sleep_until(clock.now() + 3.0)
    assert np.linalg.norm(vehicle.telemetry().p_world - (here + [1.0, 0.0, 0.0])) < 0.05


def test_the_gcs_failsafe_is_a_takeover_once_the_link_is_back(sim, vehicle):
    # As the real ArduCopter does (tests/ardupilot/test_contract.py): FS_GCS_TIMEOUT's RTL is a mode the
    # mission never asked for, seen in the first heartbeat after the link returns; the mission must yield.
    clock = SimClock(sim)
    airborne(vehicle, clock)
    vehicle.set_position_target(vehicle.telemetry().p_world + [2.0, 0.0, 0.0], 0.0)  # a path to retrace
    clock.sleep_until(clock.now() + 4.0)
    t0 = clock.now()
    vehicle.inject_link_loss(t0, vehicle.gcs_failsafe_s + 2.0)
    clock.sleep_until(t0 + vehicle.gcs_failsafe_s + 1.0)
    assert vehicle.telemetry().mode == "GUIDED" and vehicle.takeover_mode is None  # the last heard, frozen
    clock.sleep_until(t0 + vehicle.gcs_failsafe_s + 2.1)
    assert vehicle.telemetry().mode == "RTL" and vehicle.takeover_mode == "RTL"


def test_the_link_loss_failsafe_retraces_the_path_no_lower_than_where_it_began(sim, vehicle):
    # Fly out low (as to a grasp by the table), climb, go on; lose the link: SmartRTL retraces the
    # path home, but stays at the altitude it began at over the low stretch (no object meets the table).
    clock = SimClock(sim)
    airborne(vehicle, clock, 1.3)
    for target in ([-1.6, -2.2, 0.9], [-1.0, -2.2, 0.9], [-1.0, -1.6, 1.3]):
        vehicle.set_position_target(np.array(target), 0.0)
        clock.sleep_until(clock.now() + 3.0)
    t0 = clock.now()
    vehicle.inject_link_loss(t0, 30.0)
    zs = []
    while clock.now() < t0 + 20.0 and vehicle.telemetry().link_age_s >= 0.0:
        clock.sleep_until(clock.now() + 0.1)
        s = sim.drone_state()
        if np.linalg.norm(s.p_world[:2] - sim.layout.home_m) > 0.3:  # the return, before the landing
            zs.append(s.p_world[2])
        if not sim.motors_enabled:
            break
    assert zs and min(zs) > 1.2, min(zs)
    assert np.linalg.norm(sim.drone_state().p_world[:2] - sim.layout.home_m) < 0.15 and not sim.collisions


def test_gripper_command(sim, vehicle):
    clock = SimClock(sim)
    vehicle.gripper(GripperCommand.CLOSE)
    clock.sleep_until(clock.now() + 0.6)
    assert vehicle.telemetry().gripper_closed
    vehicle.gripper(GripperCommand.OPEN)
    assert not vehicle.telemetry().gripper_closed


def test_clocks(sim):
    clock = SimClock(sim)
    assert isinstance(clock, Clock) and isinstance(WallClock(), Clock)
    clock.sleep_until(0.5)
    assert clock.now() == pytest.approx(0.5)
    wall = WallClock()
    wall.sleep_until(wall.now() + 0.01)
    assert wall.now() >= 0.01


def test_a_stalled_mocap_holds_then_lands_and_disarms(sim, vehicle):
    # The sim's mocap_dropout fault: the autopilot's position source stops in flight.
    clock = SimClock(sim)
    airborne(vehicle, clock)
    here = vehicle.telemetry().p_world.copy()
    t0 = clock.now()
    vehicle.inject_position_loss(t0)
    clock.sleep_until(t0 + 0.2)
    assert vehicle.telemetry().mode == "HOLD" and vehicle.takeover_mode == "HOLD"
    assert not vehicle.set_position_target(here + [1.0, 0.0, 0.0], 0.0).accepted  # no position to fly to
    clock.sleep_until(t0 + vehicle.ekf_failsafe_s - 0.2)
    assert vehicle.telemetry().mode == "HOLD" and np.linalg.norm(sim.drone_state().p_world - here) < 0.05
    clock.sleep_until(t0 + vehicle.ekf_failsafe_s + 0.2)
    assert vehicle.telemetry().mode == "LAND"
    while clock.now() < t0 + 30.0 and sim.motors_enabled:
        clock.sleep_until(clock.now() + 0.2)
    assert sim.drone_state().landed and not sim.motors_enabled


def test_the_autopilot_flies_on_its_estimate_not_the_truth(sim):
    """With a drifting estimate (VIO-like, no noise), telemetry reaches the target while the vehicle truly
    stands off it by the estimate's error: where a real vehicle flying on VIO ends up."""
    from dronevla_cli.config.realism_vehicle import EstimationModel
    from dronevla_cli.vehicle.estimator import StateEstimator

    est = StateEstimator(EstimationModel(drift_per_m=0.05), np.random.default_rng(2))
    clock = SimClock(sim)
    with SimVehicle(sim, geofence=FENCE, estimator=est) as v:
        airborne(v, clock, 1.0)
        target = np.array([1.5, 1.5, 1.0])
        t_end = clock.now() + 8.0
        while clock.now() < t_end:
            v.set_position_target(target, 0.0)
            clock.sleep_until(clock.now() + 0.02)
        tel, truth = v.telemetry(), sim.drone_state().p_world
    drift = tel.p_world - truth
    assert np.linalg.norm(drift) > 0.1  # 5% of the 2+ m flown (take-off included)
    assert np.allclose(tel.p_world, target, atol=0.02)  # the estimate says: there
    assert np.linalg.norm(truth - target) > 0.1  # the truth: off by the estimate's error
