"""The fault schedule's one rule beyond each fault's own trigger: an outage (link, mocap) and a walk at the
drone never run at once (eval/faults.py, OUTAGES and WALKS_AT_DRONE; seed 6045 of --faults all)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from dronevla_cli.config.loader import load_yaml_model
from dronevla_cli.config.world import WorldSpec
from dronevla_cli.eval.faults import build_faults
from dronevla_cli.resources import shipped_world
from dronevla_cli.types import Telemetry


class _Log:
    def __init__(self) -> None:
        self.events: list[tuple[str, str]] = []

    def log_event(self, kind: str, **fields) -> None:
        self.events.append((fields["fault"], fields["phase"]))


class _Sim:
    """Just what the walk reads and moves: the person, standing 3 m in front of a drone that faces them."""

    def __init__(self) -> None:
        self.world = load_yaml_model(shipped_world(), WorldSpec)
        self.person = np.array([-2.0, 2.0])

    def person_position(self) -> np.ndarray:
        return self.person

    def move_person(self, q, yaw) -> None:
        self.person = np.asarray(q, dtype=float)


def _telemetry() -> Telemetry:
    return Telemetry(t=0.0, p_world=np.array([1.0, 2.0, 1.3]), v_world=np.zeros(3),
                     q_world_body=np.array([0, 0, 0, 1.0]), yaw_rad=np.pi, armed=True, mode="GUIDED",
                     landed=False, battery_frac=0.9, link_age_s=0.0, gripper_closed=True)  # fmt: skip


def _fly(names: list[str], seed: int, until_s: float = 30.0) -> list[tuple[float, str, str]]:
    """(t, fault, phase) over a hovering delivery leg at 50 Hz."""
    faults = build_faults(names, seed)
    link = SimpleNamespace(inject_link_loss=lambda t, d: None)
    for f in faults:
        f.attach(SimpleNamespace(vehicle=link, link=link, sim=_Sim()))
    log, out = _Log(), []
    for i in range(int(until_s * 50)):
        t = 0.02 * i
        state = "deliver_lift" if t < 0.5 else "deliver_transit"
        for f in faults:
            n = len(log.events)
            f.step(t, state, _telemetry(), log)
            out += [(round(t, 2), *e) for e in log.events[n:]]
    return out


def _seed_where_they_would_overlap() -> int:
    """A seed whose drawn link loss begins inside the drawn walk's window (both on the delivery leg)."""
    for seed in range(200):
        link, walk = build_faults(["link_loss", "person_walks_at_drone"], seed)
        inside = walk.delay_s < link.delay_s < walk.delay_s + walk.duration_s
        if link.trigger_states == ("deliver_transit",) and inside:
            return seed
    raise AssertionError("no overlapping draw in 200 seeds")


def test_a_link_loss_waits_for_a_walk_at_the_drone_to_end_and_then_happens():
    seed = _seed_where_they_would_overlap()
    events = _fly(["link_loss", "person_walks_at_drone"], seed)
    starts = {f: t for t, f, p in events if p == "start"}
    ends = {f: t for t, f, p in events if p == "end"}
    assert ("link_loss", "deferred") in [(f, p) for _, f, p in events]
    # The outage began on the tick the walk ended, never inside it; both happened.
    assert starts["link_loss"] >= ends["person_walks_at_drone"] > starts["person_walks_at_drone"]
    assert starts["link_loss"] - ends["person_walks_at_drone"] <= 0.02 + 1e-9


def test_without_the_rule_that_draw_overlaps_and_unrelated_faults_are_not_held_back():
    seed = _seed_where_they_would_overlap()
    faults = build_faults(["link_loss", "person_walks_at_drone", "wind_gust", "person_moves"], seed)
    by_name = {f.name: f for f in faults}
    assert [g.name for g in by_name["link_loss"].excludes] == ["person_walks_at_drone"]
    assert [g.name for g in by_name["person_walks_at_drone"].excludes] == ["link_loss"]
    assert by_name["wind_gust"].excludes == [] and by_name["person_moves"].excludes == []
    # The same two faults built one by one (no rule) start inside each other's window: the test above
    # would see the overlap it forbids.
    for f in faults:
        f.excludes = []
    link, walk = by_name["link_loss"], by_name["person_walks_at_drone"]
    assert walk.delay_s < link.delay_s < walk.delay_s + walk.duration_s
