"""Missions (missions/*.yaml): the phases flown, altitudes, speeds, safety margins, retries, timeouts.

mission = load_mission("survey")              # dronevla_cli.config.loader
mission.timeouts_s.for_state("approach_align")
"""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import ConfigDict, Field, model_validator

from dronevla_cli.config.base import NonNegFloat, PositiveFloat, Strict

Phase = Literal[
    "preflight",
    "takeoff",
    "survey",
    "locate",
    "plan",
    "approach",
    "grasp",
    "deliver",
    "handover",
    "return",
    "land",
]
PHASES = get_args(Phase)  # in flight order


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
    # The autopilot's own link-loss action, and ours once the link is back. Land in place: a return flown
    # while the link is down is flown blind, without the person guard (seed 182's SmartRTL retraced its
    # path through where the person had walked meanwhile, 0.70 m from them).
    failsafe: Literal["return", "land"] = "land"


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
    phases: list[Phase] = list(PHASES)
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
