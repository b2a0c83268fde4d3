"""Looking for the person who asks before handing over to them: the handover needs a fresh view of them.

Seed 7317 (`person_moves`): the person stepped 1.7 m aside while the delivery leg flew with the camera
turned away; no view placed them for 10.6 s, and the handover aligned on, and presented the cup to, the empty
spot where they had stood, 1.3 m from where they stood unseen. A tracker that loses its subject looks again
before it acts on the old estimate: at where the subject was, then where its motion led, then all round
(a hovering drone's search turns on the spot: it sees the room without flying at anyone it cannot see).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from dronevla_cli.geometry import wrap_angle
from dronevla_cli.mission.context import MissionContext
from dronevla_cli.mission.world_model import PersonEstimate
from dronevla_cli.types import Setpoint

# The handover goes on only with a view of the person this recent. At the pre-handover point, facing them,
# the pose estimator sees them in most frames (12.5 frames a second under `full` perception), so a second
# without a view is already rare; 2 s leaves room for a few misses in a row.
PERSON_FRESH_S = 2.0
LOOK_DWELL_S = 1.0  # each look waits this long, once turned, for a view (a dozen frames)
LOOK_TURNED_RAD = math.radians(6)  # turned to a look's bearing within this
LOOK_APART_RAD = math.radians(20)  # a second look this near the first adds nothing (the image is 60 deg wide)
WALK_AHEAD_MAX_S = 3.0  # how far along their last walk to look: at most this long at its pace
SWEEP_RATE_RAD_S = 0.5  # all round, slowly enough that a person stays in the image for two seconds
# Found, it holds this long facing them before the handover goes on: the track is smoothed over the views
# (each one moves it 30% of the way), so its first view after the search leaves it 70% back at the old
# spot; a dozen views bring it to within 2%, and the handover then plans from where they stand.
SETTLE_S = 1.0

Search = Literal["fresh", "searching", "found", "lost"]


def person_fresh(ctx: MissionContext, person: PersonEstimate | None) -> bool:
    """Whether a view showed the person who asks where their track is within PERSON_FRESH_S."""
    return person is not None and ctx.t - person.seen_t <= PERSON_FRESH_S


def look_bearings(p_xy: np.ndarray, person: PersonEstimate, unseen_s: float) -> list[float]:
    """World yaws to look along from `p_xy`, in order: at the track, then where their last walk led."""
    looks = [_bearing(p_xy, person.p_xy)]
    if float(np.hypot(*person.v_xy)) > 0.0:
        ahead = person.p_xy + person.v_xy * min(unseen_s, WALK_AHEAD_MAX_S)
        led = _bearing(p_xy, ahead)
        if abs(float(wrap_angle(led - looks[0]))) > LOOK_APART_RAD:
            looks.append(led)
    return looks


def _bearing(p_from: np.ndarray, p_to: np.ndarray) -> float:
    d = np.asarray(p_to[:2], dtype=float) - np.asarray(p_from[:2], dtype=float)
    return math.atan2(float(d[1]), float(d[0]))


@dataclass
class SearchState:
    """A search under way: where it holds, the looks still to make, and the sweep once they are made."""

    t0: float
    p_hold: np.ndarray
    looks: list[float]
    turn_sign: float  # the sweep's way round: towards where the last walk led, else anticlockwise
    turned_t: float | None = None  # when the drone had turned to the current look
    sweep: tuple[float, float] | None = None  # (t, yaw) the sweep began at
    found_t: float | None = None  # when the first view of them since the search began came


class PersonSearch:
    """Holds the drone where it is and turns it until a view of the person who asks comes, or all round."""

    def __init__(self, ctx: MissionContext) -> None:
        self.ctx = ctx
        self.s: SearchState | None = None

    def reset(self) -> None:
        self.s = None

    @property
    def unseen_s(self) -> float:
        person = self.ctx.beliefs.wm.person
        return math.inf if person is None else self.ctx.t - person.seen_t

    def tick(self) -> Search:
        """Where the search stands: "fresh" (seen, no search), "searching" (it set the setpoint), "found" (a
        search saw them, and held facing them for SETTLE_S) or "lost" (a whole turn saw no one)."""
        ctx = self.ctx
        person = ctx.beliefs.wm.person
        if person is None:
            return "lost"
        if person_fresh(ctx, person):
            return "fresh" if self.s is None else self._settle(self.s, person)
        s = self.s if self.s is not None else self._start(person)
        s.found_t = None
        yaw_cmd = self._look_yaw(s)
        if yaw_cmd is None:
            return "lost"
        ctx.setpoint = Setpoint(s.p_hold.copy(), yaw_cmd)
        return "searching"

    def _settle(self, s: SearchState, person: PersonEstimate) -> Search:
        """Seen again: hold facing them until their track has settled (SETTLE_S), then "found"."""
        ctx = self.ctx
        if s.found_t is None:
            s.found_t = ctx.t
            ctx.log.event("person_found", searched_s=round(ctx.t - s.t0, 2),
                          at_xy=person.p_xy.round(3).tolist())  # fmt: skip
        if ctx.t - s.found_t < SETTLE_S:
            ctx.setpoint = Setpoint(s.p_hold.copy(), _bearing(s.p_hold, person.p_xy))
            return "searching"
        self.s = None
        return "found"

    def _start(self, person: PersonEstimate) -> SearchState:
        ctx = self.ctx
        looks = look_bearings(ctx.p[:2], person, self.unseen_s)
        turn = 1.0 if len(looks) < 2 else math.copysign(1.0, float(wrap_angle(looks[1] - looks[0])))
        self.s = SearchState(ctx.t, ctx.p.copy(), looks, turn)
        ctx.log.event("person_search", unseen_s=round(self.unseen_s, 2),
                      last_xy=person.p_xy.round(3).tolist())  # fmt: skip
        return self.s

    def _look_yaw(self, s: SearchState) -> float | None:
        """This tick's yaw: the current look's bearing until it has waited LOOK_DWELL_S there, then the
        sweep's, advancing at SWEEP_RATE_RAD_S from the last look; None once the sweep went all round."""
        ctx = self.ctx
        while s.looks:
            if abs(float(wrap_angle(ctx.yaw - s.looks[0]))) < LOOK_TURNED_RAD and s.turned_t is None:
                s.turned_t = ctx.t
            if s.turned_t is None or ctx.t - s.turned_t < LOOK_DWELL_S:
                return s.looks[0]
            s.looks.pop(0)
            s.turned_t = None
        if s.sweep is None:
            s.sweep = (ctx.t, ctx.yaw)
        turned = SWEEP_RATE_RAD_S * (ctx.t - s.sweep[0])
        if turned >= 2 * math.pi:
            return None
        return float(wrap_angle(s.sweep[1] + s.turn_sign * turned))
