"""What the mission believes about the world: fused object positions, the person, the target.

Fed only by perception outputs (detections, human poses) and telemetry; never by the simulator's
ground truth, so the same mission logic runs unchanged on a real vehicle.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from dronevla_cli.geometry import invert_transform, transform_points, wrap_angle
from dronevla_cli.perception.human import (
    appearance_distance,
    facing_seen_square,
    human_yaw,
    torso_center,
    whole_torso_center,
)
from dronevla_cli.perception.localize import ObjectFuser, localize_detection, project, robust_box_depth
from dronevla_cli.types import LANDMARK_INDEX, Detection, Frame, HumanPose

# The person's velocity: the least-squares slope of the raw views over the last PERSON_V_WINDOW_S
# (a longer baseline than two frames: the pose noise of a few cm would read as half a metre per second).
PERSON_V_WINDOW_S = 1.0
# The same slope over the last PERSON_V_RECENT_S only: noisier, but it lags a walk that just began less
# (0.5 s into a walk the 1 s slope reads about 70% of its pace); the guard takes the faster of the two.
PERSON_V_RECENT_S = 0.5
PERSON_V_MIN_SPAN_S = 0.3
PERSON_V_DEADBAND_M_S = 0.2  # a standing person sways; slower than this is standing
PERSON_MAX_SPEED_M_S = 2.5  # a walking person's limit (ISO 13855 assumes 1.6 m/s)
# A view further from the last accepted one than the person can walk, plus this, is an outlier (a keypoint
# lift through the wall's depth behind the person jumps metres; a half-seen torso's centre errs ~0.2 m).
PERSON_GATE_NOISE_M = 0.4
PERSON_REINIT_VIEWS = 3
# Telling people apart: two torso colour signatures further apart than this (Bhattacharyya) are two people;
# a second view in one frame this far from the person who asks is someone else, whatever its colours.
APPEARANCE_SAME = 0.5
BYSTANDER_APART_M = 0.8
# A view of unknown colours this far from the person who asks, while they stand, is not taken for them.
STRANGER_M = 1.5
STRANGER_UNSEEN_M_S = 0.15  # how much further a view may lie per second the person went unseen
BYSTANDER_CONFIRM_VIEWS = 3
# A confirmed bystander's track is dropped once no view has joined it for BYSTANDER_EXPIRE_S and, since its
# last view, BYSTANDER_EXPIRE_LOOKS frames have looked at its spot and seen no one there: the chest inside
# the image (LOOK_EDGE_FRAC in from its edges), within the pose detector's range (LOOK_RANGE_M: MediaPipe
# Pose finds people within about 4 m), and nothing nearer the camera in front of it. Out of view, out of
# range or hidden it is kept: they may still stand there unseen. Ten empty looks: a person seen from behind
# is missed about a third of the time (0.3^10 ~ 6e-6). (Seed 179: a track 0.8 m off where the bystander
# stood, from views lifted nearer, was never dropped and shut every way to the person who asks.)
BYSTANDER_EXPIRE_S = 3.0
BYSTANDER_EXPIRE_LOOKS = 10
LOOK_RANGE_M = (0.8, 4.0)
LOOK_EDGE_FRAC = 0.1
LOOK_HIDDEN_M = 0.3  # the depth at the spot's pixel this much nearer than the spot: something hides it
CHEST_Z_M = 1.1  # where a track's chest is looked for when its last view gave no torso height
# A view starts a new person's track only with this many of the four torso joints visible, and with one
# more within BYSTANDER_APART_M of the person who asks: a torso seen by a lone joint has a centre lifted
# through whatever lies by it, and a chest's colours read from a sliver are no evidence that someone else
# stands where the person who asks stands (seed 1020: views of them with a shoulder and the opposite hip in
# view read other colours and started a "bystander" on them; a lone shoulder lifted onto the table then
# dragged it to 0.54 m from the drone). Such views still fuse into a track that exists; a bystander walking
# in is first seen with both shoulders, the hips behind the table (seed 3 of `second_person_enters`).
NEW_TRACK_MIN_TORSO_JOINTS = 2
NEW_TRACK_NEAR_PERSON_MIN_TORSO_JOINTS = 3
TORSO_JOINTS = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")
BYSTANDER_TENTATIVE_S = 1.0
# A view nearer the camera on its line of sight to the person who asks (within this bearing, the track
# seen this recently) is them lifted onto something in front of them: a depth outlier, not a second person.
LIFT_RAY_RAD = math.radians(10.0)
LIFT_SEEN_S = 1.0
# A side-on view reading a facing more than this off the track's is taken only once the next side-on view
# agrees with it (within FACING_AGREE_RAD): side-on, the depth alone says which shoulder is nearer, and the
# far one's pixel shows the near side's surface, so a lone view reads the body reversed now and then (seed
# 1073's run here: 2 of 20 side-on views 120-175 degrees off, each one turning the track 36-52 degrees).
FACING_REVERSED_RAD = math.pi / 2
FACING_AGREE_RAD = math.pi / 4
# A person whose track moved this far since a view saw them square on has a provisional facing again.
FACING_MOVED_M = 0.5
STANDING_M_S = 0.45
# A view that shows none of the torso (at the handover the drone is too close for it) still shows that the
# person is there when its joints lie this near the track: an arm's reach (~0.75 m) and the views' error.
# Seed 7317: views of only a foot and a finger of the person, 1.6 m from their stale track, are no such view.
HANDS_NEAR_M = 1.0

# Association by position (`associate_by="position"`): a view joins the nearest track within
# max(ASSOC_K * sigma, ASSOC_MIN_M), sigma combining the view's and the track's; a view near no track
# starts one. The floor sits under the table's closest object spacing (footprints >= 8 cm apart, so
# centres >= 15 cm) and above the spread of views of one object from different sides (a few cm).
ASSOC_K = 3.0
ASSOC_MIN_M = 0.10
# A held object's views lie where the gripper carries it, give or take its settling in the fingers and the
# close-range localisation of a box that fills the image.
HELD_GATE_M = 0.10
# A target a missed grasp pushed or dropped lies within this of where it stood (the fingers' reach and a
# short fall), found again by its description where no other track claims the view.
MOVED_GATE_M = 0.5


def association_for(detector: Any) -> Literal["label", "position"]:
    """How the world model tells objects apart: by label where the detector names object instances (the
    sim's oracle in the ideal world), else by position (Grounding DINO, or the oracle naming boxes by
    description under a realism profile). Fault and latency wrappers forward `names_instances`."""
    return "label" if getattr(detector, "names_instances", False) else "position"


def track_velocity(track: list[tuple[float, np.ndarray]]) -> np.ndarray:
    """(2,) m/s from [(t, p_xy)]: the least-squares slope, zero when too short or within the deadband."""
    if len(track) < 3 or track[-1][0] - track[0][0] < PERSON_V_MIN_SPAN_S:
        return np.zeros(2)
    t = np.array([x[0] for x in track])
    p = np.array([x[1] for x in track])
    t = t - t.mean()
    v = (t[:, None] * (p - p.mean(axis=0))).sum(axis=0) / float((t * t).sum())
    speed = float(np.linalg.norm(v))
    if speed < PERSON_V_DEADBAND_M_S:
        return np.zeros(2)
    return v * min(1.0, PERSON_MAX_SPEED_M_S / speed)


def _looked_at(frame: Frame, est: PersonEstimate) -> bool:
    """Whether `frame` shows where `est` stands, at chest height: in the image, within LOOK_RANGE_M, and the
    depth there not LOOK_HIDDEN_M nearer (no depth reading: no evidence either way, not looked at)."""
    z_chest = CHEST_Z_M
    if est.pose is not None:
        torso = est.pose.keypoints_world[[LANDMARK_INDEX[n] for n in TORSO_JOINTS], 2]
        if np.all(np.isfinite(torso)):
            z_chest = float(np.mean(torso))
    p_cam = transform_points(invert_transform(frame.T_world_cam), np.array([[*est.p_xy, z_chest]]))[0]
    depth_m = float(p_cam[2])
    if not LOOK_RANGE_M[0] <= depth_m <= LOOK_RANGE_M[1]:
        return False
    u, v = project(p_cam, frame.intrinsics)
    k = frame.intrinsics
    du, dv = LOOK_EDGE_FRAC * k.width, LOOK_EDGE_FRAC * k.height
    if not (du <= u < k.width - du and dv <= v < k.height - dv):
        return False
    seen = float(frame.depth_m[int(v), int(u)])
    return math.isfinite(seen) and seen > 0.0 and seen >= depth_m - LOOK_HIDDEN_M


def colours_differ(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Whether two torso colour signatures are two people's (unknown colours: not)."""
    return a is not None and b is not None and appearance_distance(a, b) > APPEARANCE_SAME


def box_half_width_m(frame: Frame, det: Detection) -> float:
    """Half the box's width in metres at its depth: a radius estimate for aiming at the centre."""
    depth = robust_box_depth(frame.depth_m, det.box_xyxy)
    if depth is None:
        return 0.0
    x0, _, x1, _ = det.box_xyxy
    return float(np.clip(0.5 * (x1 - x0) * depth / frame.intrinsics.fx, 0.0, 0.08))


@dataclass
class PersonEstimate:
    """Smoothed position (xy, the body axis) and facing yaw of the person."""

    p_xy: np.ndarray
    facing_yaw: float | None
    t: float
    n_views: int = 1
    pose: HumanPose | None = None
    last_xy: np.ndarray | None = None  # the latest observation, unsmoothed: what the safety guard uses
    last_t: float = -math.inf
    v_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))  # m/s, from the recent raw views
    track: list = field(default_factory=list)  # [(t, p_xy)] of the raw views in the last PERSON_V_WINDOW_S
    accepted_xy: np.ndarray | None = None  # the last view that passed the plausibility gate, and when
    accepted_t: float = -math.inf
    rejected: list = field(default_factory=list)  # [(t, p_xy)]: the implausible views since then
    facing_square: bool = True  # the facing came from a view that saw the body square on (else provisional)
    facing_xy: np.ndarray | None = None  # where they stood at the last square view (moved since: provisional)
    appearance: np.ndarray | None = None  # the torso's colour signature, smoothed over the views
    facing_doubt: float | None = None  # a side-on view's facing far off the track's, until the next agrees
    empty_looks: int = 0  # frames that looked at where the track stands and saw no one, since its last view
    views_at_look: int = 0  # n_views when the last frame looked: a view joined since if n_views grew
    near_view_t: float = -math.inf  # the last view of only their limbs, by the track (`HANDS_NEAR_M`)

    @property
    def seen_t(self) -> float:
        """When a view last showed them where the track is: one fused into it, or one of their limbs by it."""
        return max(self.t, self.near_view_t)

    @property
    def v_recent_xy(self) -> np.ndarray:
        """(2,) m/s: the slope of the views in the last PERSON_V_RECENT_S (zero while too few)."""
        if not self.track:
            return np.zeros(2)
        t_last = self.track[-1][0]
        return track_velocity([x for x in self.track if t_last - x[0] <= PERSON_V_RECENT_S])


@dataclass
class WorldModel:
    """Beliefs the mission acts on; updated from each processed frame."""

    objects: ObjectFuser = field(default_factory=ObjectFuser)
    seen_scores: dict[str, float] = field(default_factory=dict)  # label -> best score
    seen_descriptions: dict[str, str] = field(default_factory=dict)  # label -> e.g. "red cup"
    target_hits: dict[str, int] = field(
        default_factory=dict
    )  # label -> detections answering the target query
    target_label: str | None = None
    target_last_seen_t: float = -math.inf
    target_detection: Detection | None = None
    target_frame: Frame | None = None
    person: PersonEstimate | None = None  # the person who asks (the track the mission started with)
    bystanders: list[PersonEstimate] = field(default_factory=list)  # everyone else seen (confirmed tracks)
    # New tracks of someone else, until BYSTANDER_CONFIRM_VIEWS views confirm them (a lone view that lifted
    # through the wrong depth starts one too, and is forgotten after BYSTANDER_TENTATIVE_S unseen).
    tentative: list[PersonEstimate] = field(default_factory=list)
    person_alpha: float = 0.3  # smoothing of the person's position between views
    # The pose estimator places hidden joints by the skeleton's shape about depth-lifted ones (the sim's
    # `lift: depth`): centre a half-hidden torso on all four joints, set the facing from square views.
    pose_hidden_joints_placed: bool = False
    min_target_score: float = 0.5  # Grounding DINO's usual box threshold is 0.35-0.5
    # "label": a detection's label names one object (the sim's ideal detector: its instance id).
    # "position": labels are descriptions ("red cup", as Grounding DINO gives them), so views are
    # associated with tracks by their 3-D position; a track's description is the majority of its labels.
    associate_by: Literal["label", "position"] = "label"
    votes: dict[str, Counter] = field(default_factory=dict)  # track -> its detections' labels
    n_tracks: int = 0
    # The target in the camera's frame while the gripper holds it (`hold_target`): it moves with the drone,
    # so its views are looked for there, not at its track on the table, and do not move that track.
    held_in_cam: np.ndarray | None = None
    extent_m: dict[str, float] = field(default_factory=dict)  # track -> the widest of its views (m)
    # The fingers let go of (or never held) the target after touching it: it may lie away from its track,
    # pushed or dropped, until a view finds it again (`expect_target_moved`).
    target_moved: bool = False

    def add_detections(self, frame: Frame, detections: list[Detection], target_query: str | None) -> None:
        if self.associate_by == "position":
            self._add_by_position(frame, detections, target_query)
            return
        for det in detections:
            offset = box_half_width_m(frame, det)
            if not self.objects.add_detection(frame, det, surface_offset_m=offset):
                continue
            self._count(det.label, det, target_query)
            if target_query is None or det.query != target_query:
                self.seen_descriptions.setdefault(det.label, det.query)

    def _count(self, key: str, det: Detection, target_query: str | None) -> None:
        self.seen_scores[key] = max(self.seen_scores.get(key, 0.0), det.score)
        # Weak boxes are an open-vocabulary detector's typical false positives: they refine a
        # position but do not count as evidence that this is the object asked for.
        if target_query is not None and det.query == target_query and det.score >= self.min_target_score:
            self.target_hits[key] = self.target_hits.get(key, 0) + 1

    def _add_by_position(self, frame: Frame, detections: list[Detection], target_query: str | None) -> None:
        for det, key, p_world, depth_m, width_m in self._associate(frame, detections, new_tracks=True):
            if key is None or not self.objects.add(key, p_world, depth_m):
                continue
            self.extent_m[key] = max(self.extent_m.get(key, 0.0), width_m)
            self._count(key, det, target_query)
            votes = self.votes.setdefault(key, Counter())
            votes[det.label] += 1
            # The most frequent label; ties go to the earliest (Counter keeps first-seen order).
            self.seen_descriptions[key] = votes.most_common(1)[0][0]

    def _associate(self, frame: Frame, detections: list[Detection], new_tracks: bool) -> list[tuple]:
        """[(detection, track key or None, p_world, depth_m, width_m)]: each view with its nearest track
        within the gate, one view per track and frame (nearest pairs first); views near no track start one
        when `new_tracks`."""
        views = []
        for det in detections:
            p = localize_detection(frame, det, surface_offset_m=box_half_width_m(frame, det))
            if p is not None:
                depth = float(transform_points(invert_transform(frame.T_world_cam), p)[2])
                # A large object's views from different sides localise different faces: its width counts.
                width_m = (det.box_xyxy[2] - det.box_xyxy[0]) * depth / frame.intrinsics.fx
                views.append((det, p, depth, width_m))
        tracks = [(k, est) for k in self.objects.labels() if (est := self.objects.estimate(k)) is not None]
        pairs = []
        for i, (det, p, depth, width_m) in enumerate(views):
            for key, (mean, _, sigma_track) in tracks:
                gap = float(np.linalg.norm(p - mean))
                sigma = math.hypot(self.objects.view_sigma_m(depth), sigma_track)
                gate = max(ASSOC_K * sigma, ASSOC_MIN_M)
                if det.label == self.seen_descriptions.get(key):
                    # A large object seen from another side localises another face: its views of the same
                    # description join it within the widest it was seen, or this view's width (a book, a
                    # screwdriver). A box of another description (a confusion) must come closer: a book's
                    # box is not a view of the cup beside it.
                    gate = max(gate, width_m, self.extent_m.get(key, 0.0))
                if gap <= gate:
                    pairs.append((gap, i, key))
        chosen: dict[int, str] = {}
        for _, i, key in sorted(pairs):
            if i not in chosen and key not in chosen.values():
                chosen[i] = key
        # A view inside a track's gate whose track another view of the frame took is a second box on one
        # object (a split box, a confusion): it starts no track of its own.
        gated = {i for _, i, _ in pairs}
        out = []
        for i, (det, p, depth, width_m) in enumerate(views):
            track: str | None = chosen.get(i)
            if track is None and new_tracks and i not in gated:
                self.n_tracks += 1
                track = f"{det.label.replace(' ', '_')}#{self.n_tracks}"
            out.append((det, track, p, depth, width_m))
        return out

    @property
    def holding_target(self) -> bool:
        """Whether the target is expected in the gripper (`hold_target`), off its table track."""
        return self.held_in_cam is not None

    def hold_target(self, frame: Frame) -> None:
        """The fingers closed on the target: from now on it is expected where it was in `frame`'s camera.
        By label (an instance id) the target is found wherever it is: nothing to do."""
        p = self.target_position()
        if self.associate_by == "position" and p is not None:
            self.held_in_cam = transform_points(invert_transform(frame.T_world_cam), p[None])[0]

    def release_target(self) -> None:
        """The gripper no longer holds the target (it missed, or let go): look for it on its track again."""
        self.held_in_cam = None

    def expect_target_moved(self) -> None:
        """A grasp touched the target and missed: it may have been pushed or dropped off its track (by
        label it is found wherever it is)."""
        self.target_moved = self.associate_by == "position"

    def doubt_facing(self) -> None:
        """The facing of the person who asks is in doubt (no hand came where it put their front): side-on
        views set it again, as for a facing only side-on views gave, until a view sees them square on. A
        view wrongly taken for square sets a facing that views from its "front", side-on by then, never
        correct (seed 7976: 92 degrees off, through two presentations at their side)."""
        if self.person is not None:
            self.person.facing_square = False

    def clear_target(self) -> None:
        """Forget the chosen target (delivered, or given up): the next one is located afresh."""
        self.target_label, self.target_detection, self.target_frame = None, None, None
        self.target_last_seen_t = -math.inf
        self.target_hits.clear()
        self.held_in_cam, self.target_moved = None, False

    def of_target(self, frame: Frame, detections: list[Detection]) -> list[Detection]:
        """The detections that are views of the chosen target: by label, or by position."""
        if self.target_label is None:
            return []
        if self.associate_by == "label":
            return [d for d in detections if d.label == self.target_label]
        if self.held_in_cam is not None:
            return self._held_views(frame, detections)
        if self.target_moved:
            self._refind_moved(frame, detections)
        return [det for det, key, *_ in self._associate(frame, detections, new_tracks=False)
                if key == self.target_label]  # fmt: skip

    def _held_views(self, frame: Frame, detections: list[Detection]) -> list[Detection]:
        """The view of the held target: the nearest to where the gripper carries it, within the gate."""
        assert self.held_in_cam is not None
        expected = transform_points(frame.T_world_cam, self.held_in_cam[None])[0]
        best: tuple[float, Detection] | None = None
        for det, _, p, _, _ in self._associate(frame, detections, new_tracks=False):
            gap = float(np.linalg.norm(p - expected))
            if gap <= HELD_GATE_M and (best is None or gap < best[0]):
                best = (gap, det)
        return [] if best is None else [best[1]]

    def _refind_moved(self, frame: Frame, detections: list[Detection]) -> None:
        """The first view of the target's description that no other track claims, within MOVED_GATE_M of
        where the target was: the target now lies there, and its track starts again from this view."""
        assert self.target_label is not None
        p_track = self.target_position()
        what = self.seen_descriptions.get(self.target_label)
        if p_track is None or what is None:
            return
        best = None
        for det, key, p, depth, _ in self._associate(frame, detections, new_tracks=False):
            gap = float(np.linalg.norm(p - p_track))
            if key == self.target_label:
                self.target_moved = False  # still on its track: nothing moved it
                return
            if key is None and det.label == what and gap <= MOVED_GATE_M and (best is None or gap < best[0]):
                best = (gap, p, depth)
        if best is not None:
            self.objects.reset(self.target_label)
            self.objects.add(self.target_label, best[1], best[2])
            self.target_moved = False

    def update_target(self, frame: Frame, detections: list[Detection]) -> Detection | None:
        """The detection of the chosen target in this frame (best score), refreshing last-seen time."""
        if self.target_label is None:
            return None
        mine = self.of_target(frame, detections)
        if not mine:
            return None
        best = max(mine, key=lambda d: d.score)
        self.target_last_seen_t = frame.t
        self.target_detection = best
        self.target_frame = frame
        return best

    def choose_target(self, min_views: int = 3) -> str | None:
        """The label seen most often as an answer to the target query (ties: higher score)."""
        candidates = [
            (n, self.seen_scores.get(lbl, 0.0), lbl) for lbl, n in self.target_hits.items() if n >= min_views
        ]
        if not candidates:
            return None
        return max(candidates)[2]

    def target_position(self) -> np.ndarray | None:
        if self.target_label is None:
            return None
        est = self.objects.estimate(self.target_label)
        return None if est is None else est[0]

    @property
    def people(self) -> list[PersonEstimate]:
        """Every person tracked: the person who asks first (`person`), then the bystanders."""
        return ([] if self.person is None else [self.person]) + self.bystanders

    def add_person(self, poses: list[HumanPose], p_camera_xy: np.ndarray | None = None) -> None:
        """Fuse the views of people in one frame (`p_camera_xy`: where the camera saw them from, for the
        facing's check). The person who asks keeps `person`, the track the mission started with; a view
        whose torso another person's colours (`appearance`) is never theirs, and starts or joins a bystander
        track (`bystanders`), as does the second view in a frame that sees two people apart."""
        if not poses:
            return
        views, hands = [], None
        for pose in poses:
            p_xy = self._torso_xy(pose)
            if p_xy is not None:
                views.append((pose, p_xy))
            elif hands is None and not self._someone_else(pose):
                hands = pose
        alone = len(poses) == 1 and not self.bystanders and not self.tentative
        if alone and not (self._someone_else(poses[0]) or (views and self._stranger(*views[0], p_camera_xy))):
            self._add_requester_view(poses[0], p_camera_xy)  # one person, as it always was
            return
        if hands is not None and self.person is not None:
            self._keep_limbs_view(self.person, hands)  # too close to see the torso: keep it for its hands
        first = self._requester_view(views, p_camera_xy)
        if first is not None:
            self._add_requester_view(views[first][0], p_camera_xy)
        for i, (pose, p_xy) in enumerate(views):
            if i != first:
                self._add_bystander_view(pose, p_xy)
        self._drop_doubles()
        t = max(p.t for p in poses)
        self.tentative = [b for b in self.tentative if t - b.last_t <= BYSTANDER_TENTATIVE_S]

    def forget_unseen(self, frame: Frame) -> list[PersonEstimate]:
        """Drop the bystander tracks the camera has looked for, and not found, long enough (see
        BYSTANDER_EXPIRE_S); call once per perceived frame, after `add_person`. Returns the tracks dropped."""
        gone = []
        for b in self.bystanders:
            if b.n_views != b.views_at_look:
                b.views_at_look, b.empty_looks = b.n_views, 0  # a view joined: seen, not missing
            elif _looked_at(frame, b):
                b.empty_looks += 1
            if frame.t - b.t >= BYSTANDER_EXPIRE_S and b.empty_looks >= BYSTANDER_EXPIRE_LOOKS:
                gone.append(b)
        self.bystanders = [b for b in self.bystanders if all(b is not g for g in gone)]
        return gone

    def _torso_xy(self, pose: HumanPose) -> np.ndarray | None:
        """(2,) where the torso's joints say the person stands; None while no torso joint is seen. A
        depth-lifted torso reads the body's surface toward the camera, 0.047-0.063 m (medians over three
        flown missions under `paper`) in front of its axis: left in, as margin."""
        centre = whole_torso_center(pose) if self.pose_hidden_joints_placed else torso_center(pose)
        return None if centre is None else np.asarray(centre[0][:2], dtype=float)

    def _requester_view(self, views: list[tuple[HumanPose, np.ndarray]],
                        p_camera_xy: np.ndarray | None = None) -> int | None:  # fmt: skip
        """Which view is the person who asks: of those in their colours, the nearest to their track, unless a
        bystander's track is nearer it (None: none is theirs)."""
        mine = [i for i, (pose, p_xy) in enumerate(views) if not self._stranger(pose, p_xy, p_camera_xy)]
        if not mine or self.person is None:
            return mine[0] if mine else None
        ref = self.person.accepted_xy if self.person.accepted_xy is not None else self.person.p_xy
        first = min(mine, key=lambda i: float(np.linalg.norm(views[i][1] - ref)))
        pose, p_xy = views[first]
        # In their colours it is theirs; of unknown colours, the nearer track's.
        unknown = pose.appearance is None
        if unknown and self._nearest_bystander(p_xy, pose) is not None and not self._nearer_the_person(p_xy):
            return None
        return first

    def _stranger(self, pose: HumanPose, p_xy: np.ndarray, p_camera_xy: np.ndarray | None = None) -> bool:
        """Not the person who asks: in other colours, or, colours unseen, STRANGER_M from where they stand
        (a standing person does not cross the room unseen; the bystander's first partial views do), unless
        the view lies on the camera's line of sight to them, nearer: that is them, lifted through the depth
        of something in front of them (its chest's colours are then unseen too: the depth there is not a
        body's), as a depth lift does when their joints' pixels land on the table's edge."""
        if self._someone_else(pose):
            return True
        est = self.person
        if est is None or est.appearance is None or pose.appearance is not None:
            return False
        # Standing: the track reads no motion at all (under the deadband). One read walking slowly may be a
        # walk the track lags (seed 7757: a 0.87 m/s walker read 0.375 m/s left the camera's view; their
        # next three views, 2.0 m on, were a stranger's, and the back-off judged itself clear of where they
        # had been).
        standing = float(np.linalg.norm(est.v_xy)) < PERSON_V_DEADBAND_M_S
        # ... unless they went unseen long enough to have walked there: seed 1026's person walked 1.3 m while
        # the drone looked away, and every later view of them, colours unseen, was a stranger's; the drone
        # presented the cup to where they had stood until no hand came.
        unseen_s = max(pose.t - est.t, 0.0)
        far = float(np.linalg.norm(p_xy - est.p_xy)) > STRANGER_M + STRANGER_UNSEEN_M_S * unseen_s
        return standing and far and not self._lifted_in_front(est, p_xy, p_camera_xy, pose.t)

    @staticmethod
    def _lifted_in_front(est: PersonEstimate, p_xy: np.ndarray, p_camera_xy: np.ndarray | None,
                         t: float) -> bool:  # fmt: skip
        """Whether a view lies within LIFT_RAY_RAD of the camera's bearing to a track seen in the last
        LIFT_SEEN_S, nearer the camera than the track by more than BYSTANDER_APART_M."""
        ref = est.accepted_xy
        if p_camera_xy is None or ref is None or t - est.accepted_t > LIFT_SEEN_S:
            return False
        to_track, to_view = ref - p_camera_xy, p_xy - p_camera_xy
        d_track, d_view = float(np.hypot(*to_track)), float(np.hypot(*to_view))
        if d_view > d_track - BYSTANDER_APART_M or d_view < 1e-6:
            return False
        cos = float(np.dot(to_track, to_view)) / (d_track * d_view)
        return cos >= math.cos(LIFT_RAY_RAD)

    def _drop_doubles(self) -> None:
        """A bystander track near the person who asks that never showed other colours is them (views of
        unknown colours taken for someone else): it goes."""
        est = self.person
        if est is None:
            return

        apart = BYSTANDER_APART_M
        self.bystanders = [b for b in self.bystanders
                           if float(np.linalg.norm(b.p_xy - est.p_xy)) >= apart
                           or colours_differ(b.appearance, est.appearance)]  # fmt: skip

    def _someone_else(self, pose: HumanPose) -> bool:
        """Whether the view's torso colours are not those of the person who asks (unknown: not)."""
        return self.person is not None and colours_differ(self.person.appearance, pose.appearance)

    def _nearer_the_person(self, p_xy: np.ndarray) -> bool:
        assert self.person is not None
        d_person = float(np.linalg.norm(p_xy - self.person.p_xy))
        return all(d_person <= float(np.linalg.norm(p_xy - b.p_xy)) for b in self.bystanders + self.tentative)

    def _nearest_bystander(self, p_xy: np.ndarray, pose: HumanPose) -> PersonEstimate | None:
        """The bystander track the view may be: within how far they can have walked, and in their colours."""
        best = None
        for b in self.bystanders + self.tentative:
            reach_m = PERSON_MAX_SPEED_M_S * max(pose.t - b.accepted_t, 0.0) + PERSON_GATE_NOISE_M
            gap = float(np.linalg.norm(p_xy - (b.accepted_xy if b.accepted_xy is not None else b.p_xy)))
            if gap > reach_m or colours_differ(b.appearance, pose.appearance):
                continue
            if best is None or gap < best[0]:
                best = (gap, b)
        return None if best is None else best[1]

    def _add_bystander_view(self, pose: HumanPose, p_xy: np.ndarray) -> None:
        """Fuse a view of someone other than the person who asks into their track, or start one. A view near
        the person who asks, not in other colours, is none of that: a second box on their body, or someone
        behind them lifted onto them through the depth of their pixels."""
        person = self.person
        near = person is not None and float(np.linalg.norm(p_xy - person.p_xy)) < BYSTANDER_APART_M
        if near and not self._someone_else(pose):
            return
        track = self._nearest_bystander(p_xy, pose)
        if track is None:
            need = NEW_TRACK_NEAR_PERSON_MIN_TORSO_JOINTS if near else NEW_TRACK_MIN_TORSO_JOINTS
            if sum(pose.visible(n) for n in TORSO_JOINTS) < need:
                return
            self.tentative.append(PersonEstimate(p_xy=p_xy.copy(), facing_yaw=None, t=pose.t, pose=pose,
                                                  last_xy=p_xy.copy(), last_t=pose.t, accepted_xy=p_xy.copy(),
                                                  accepted_t=pose.t, appearance=pose.appearance))  # fmt: skip
            return
        track.pose = pose
        if self._plausible(track, p_xy, pose.t):
            track.last_xy, track.last_t = p_xy.copy(), pose.t
            self._fuse_view(track, p_xy, pose)
        if any(track is b for b in self.tentative) and track.n_views >= BYSTANDER_CONFIRM_VIEWS:
            self.tentative = [b for b in self.tentative if b is not track]
            self.bystanders.append(track)

    def _add_requester_view(self, pose: HumanPose, p_camera_xy: np.ndarray | None) -> None:
        """Fuse a view of the person who asks."""
        p_xy = self._torso_xy(pose)
        if p_xy is None:
            # Too close to see the torso (at the handover): keep the pose for its hands, not its position.
            if self.person is not None:
                self._keep_limbs_view(self.person, pose)
            return
        yaw, square = self._view_facing(pose, p_camera_xy)
        if self.person is None:
            self.person = PersonEstimate(p_xy=p_xy.copy(), facing_yaw=yaw, t=pose.t, pose=pose,
                                         last_xy=p_xy.copy(), last_t=pose.t, accepted_xy=p_xy.copy(),
                                         accepted_t=pose.t, facing_square=square,
                                         facing_xy=p_xy.copy() if square else None,
                                         appearance=pose.appearance)  # fmt: skip
            return
        est = self.person
        est.pose = pose
        if not self._plausible(est, p_xy, pose.t):
            return  # a lift onto something nearer (a depth outlier): not where they are, for the guard too
        # The safety guard's latest view: every plausible view, at once (a person who steps closer counts
        # now; one who cannot have got there in the time does not, until views agree: `_plausible`).
        est.last_xy, est.last_t = p_xy.copy(), pose.t
        self._fuse_view(est, p_xy, pose)
        # Someone who walks, or stands somewhere else than when a view last saw them square on, may face any
        # way: side-on views count again until a view of them standing sees them square on (else the handover
        # waits in front of where they faced before, at their side, until no hand comes: seed 161).
        walks = float(np.hypot(*est.v_xy)) >= STANDING_M_S
        moved = est.facing_xy is not None and float(np.hypot(*(est.p_xy - est.facing_xy))) > FACING_MOVED_M
        provisional = self.pose_hidden_joints_placed and (walks or moved)
        if provisional:
            est.facing_square = False
        self._fuse_facing(est, yaw, square)
        if provisional and walks:
            est.facing_square = False

    @staticmethod
    def _keep_limbs_view(est: PersonEstimate, pose: HumanPose) -> None:
        """A view without the torso: kept for its hands; it shows them where the track is (`seen_t`) only
        when its visible joints lie within HANDS_NEAR_M of it."""
        est.pose = pose
        seen = pose.visibility >= 0.5
        joints = pose.keypoints_world[seen, :2]
        joints = joints[np.all(np.isfinite(joints), axis=1)]
        if len(joints) and float(np.linalg.norm(joints.mean(axis=0) - est.p_xy)) <= HANDS_NEAR_M:
            est.near_view_t = max(est.near_view_t, pose.t)

    def _fuse_view(self, est: PersonEstimate, p_xy: np.ndarray, pose: HumanPose) -> None:
        """A plausible view into a track: its velocity, smoothed position and colours."""
        est.track = [x for x in est.track if pose.t - x[0] <= PERSON_V_WINDOW_S] + [(pose.t, p_xy.copy())]
        est.v_xy = track_velocity(est.track)
        a = self.person_alpha
        est.p_xy = (1 - a) * est.p_xy + a * p_xy
        est.t = pose.t
        est.n_views += 1
        if pose.appearance is not None:
            est.appearance = (pose.appearance if est.appearance is None
                              else (1 - a) * est.appearance + a * pose.appearance)  # fmt: skip

    def _view_facing(self, pose: HumanPose, p_camera_xy: np.ndarray | None) -> tuple[float | None, bool]:
        """(facing yaw of this view, whether it sees the body square on); every view counts as square where
        the joints are not lifted through depth (the ideal world's rule)."""
        if not self.pose_hidden_joints_placed or p_camera_xy is None:
            return human_yaw(pose), True
        return facing_seen_square(pose, p_camera_xy, hidden_placed=True)

    def _fuse_facing(self, est: PersonEstimate, yaw: float | None, square: bool) -> None:
        """Smooth the facing over the views; once a view saw the body square on, side-on views no longer
        count, and the first square view replaces what side-on views had said."""
        if yaw is None or (est.facing_square and not square):
            return
        if square:
            est.facing_xy = est.p_xy.copy()
        if est.facing_yaw is None or (square and not est.facing_square):
            est.facing_yaw, est.facing_square, est.facing_doubt = yaw, square, None
            return
        if not square and abs(float(wrap_angle(yaw - est.facing_yaw))) > FACING_REVERSED_RAD:
            doubt = est.facing_doubt
            est.facing_doubt = yaw
            if doubt is None or abs(float(wrap_angle(yaw - doubt))) > FACING_AGREE_RAD:
                return  # a lone reading this far off: the depth's reversal, until a second view says so
        est.facing_doubt = None
        a = self.person_alpha
        est.facing_yaw = float(wrap_angle(est.facing_yaw + a * wrap_angle(yaw - est.facing_yaw)))

    def _plausible(self, est: PersonEstimate, p_xy: np.ndarray, t: float) -> bool:
        """Whether a view is where the person can be: within PERSON_MAX_SPEED_M_S of the last accepted view
        plus the views' error (a lift through a wall's depth jumps metres). PERSON_REINIT_VIEWS implausible
        views in a row that agree restart the track there (the accepted one was the outlier)."""
        reach_m = PERSON_MAX_SPEED_M_S * max(t - est.accepted_t, 0.0) + PERSON_GATE_NOISE_M
        if est.accepted_xy is None or float(np.linalg.norm(p_xy - est.accepted_xy)) <= reach_m:
            est.accepted_xy, est.accepted_t, est.rejected = p_xy.copy(), t, []
            return True
        est.rejected = [*est.rejected, (t, p_xy.copy())][-PERSON_REINIT_VIEWS:]
        pts = np.array([q for _, q in est.rejected])
        spread_m = float(np.max(np.linalg.norm(pts - pts.mean(axis=0), axis=1)))
        if len(pts) < PERSON_REINIT_VIEWS or spread_m > PERSON_GATE_NOISE_M:
            return False
        # The rejected views restart the track; the caller then fuses this one into it.
        est.p_xy = pts[:-1].mean(axis=0)
        est.track = [(tr, q) for tr, q in est.rejected[:-1]]
        est.accepted_xy, est.accepted_t, est.rejected = p_xy.copy(), t, []
        return True

    def seen_summary(self, min_views: int = 2) -> list[str]:
        """What was seen in at least `min_views` frames (one-off false positives drop out), most confident
        first."""
        # Only what the survey's inventory saw: a target query's false positives have no description.
        labels = [lbl for lbl in self.objects.labels()
                  if lbl in self.seen_descriptions
                  and self.objects.estimate(lbl)[1] >= min_views]  # fmt: skip
        labels = sorted(labels, key=lambda lbl: -self.seen_scores.get(lbl, 0.0))
        return [self.seen_descriptions.get(lbl, lbl.replace("_", " ")) for lbl in labels]
