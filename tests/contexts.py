"""What several unit tests of the mission's phases build: a bare MissionContext hovering at a known pose, and
a view of a person standing (tests/mission/*)."""

from __future__ import annotations

import numpy as np

from dronevla_cli.mission.context import Components, MissionContext, MissionLog
from dronevla_cli.mission.states import MissionModel
from dronevla_cli.planning.planner import GridPlanner
from dronevla_cli.types import HumanPose, Telemetry


def bare_context(specs, p_world, events: list | None = None, table=None, yaw_rad: float = 0.0,
                 gripper_closed: bool = False) -> MissionContext:  # fmt: skip
    """A MissionContext with no vehicle, detector or policy (a phase's tick is driven by hand), hovering
    still at `p_world`; its events go to `events` as (kind, details)."""
    platform, world, mission = specs
    parts = Components(vehicle=None, detector=None, pose_estimator=None, grasp_policy=None,  # type: ignore[arg-type]
                       planner=GridPlanner(), T_body_cam=np.eye(4), table=table)  # type: ignore[arg-type]  # fmt: skip
    sink = [] if events is None else events
    log = MissionLog(event=lambda kind, **kw: sink.append((kind, kw)), path=lambda p: None,
                     message=lambda topic, m: None)  # fmt: skip
    ctx = MissionContext(mission, platform, world, task=None, parts=parts, log=log, model=MissionModel())  # type: ignore[arg-type]
    ctx.tel = Telemetry(t=0.0, p_world=np.asarray(p_world, dtype=float), v_world=np.zeros(3),
                        q_world_body=np.array([1.0, 0.0, 0.0, 0.0]), yaw_rad=yaw_rad, armed=True,
                        mode="GUIDED", landed=False, battery_frac=1.0, link_age_s=0.0,
                        gripper_closed=gripper_closed)  # fmt: skip
    return ctx


def standing_pose(t: float, center_xy, facing: float) -> HumanPose:
    """A view of a standing person centred on `center_xy`, facing `facing`: both shoulders and hips seen
    (colours unseen)."""
    kp = np.zeros((33, 3))
    left = np.array([-np.sin(facing), np.cos(facing)]) * 0.2
    for i, off in ((11, left), (12, -left), (23, left * 0.8), (24, -left * 0.8)):
        kp[i, :2] = np.asarray(center_xy) + off
        kp[i, 2] = 1.4 if i < 20 else 0.95
    vis = np.zeros(33)
    vis[[11, 12, 23, 24]] = 1.0
    return HumanPose(t=t, keypoints_px=np.zeros((33, 2)), keypoints_world=kp, visibility=vis)
