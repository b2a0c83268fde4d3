"""The topics of a dronevla mission log: one list for the recorder, the readers and the exporters.

    from dronevla_cli.record import topics as T
    log.json(T.TELEMETRY)
"""

META = "/meta"  # the mission's metadata (prompt, seed, platform, world, ...) at t = 0
# Vehicle
POSE = "/vehicle/pose"  # foxglove.PoseInFrame, every control tick
TELEMETRY = "/vehicle/telemetry"  # per control tick: p_world, state, leg (the transit leg being flown), landed
SETPOINT = "/vehicle/setpoint"  # per control tick: the setpoint sent (position or velocity, yaw, clamped)
# Camera and perception
RGB = "/camera/rgb"  # foxglove.CompressedImage (JPEG)
RGB_GRASP = "/camera/rgb_grasp"  # lossless PNG where the grasp policy decides
CAMERA_INFO = "/camera/info"  # JSON: intrinsics and T_world_cam of each frame (LogCamera reads it)
DEPTH = "/camera/depth"  # foxglove.RawImage 16UC1, millimetres, decimated
DEPTH_GRASP = "/camera/depth_grasp"  # the same, full resolution, where the grasp policy decides
SEGMENTATION = "/truth/segmentation"  # foxglove.RawImage 16UC1: object id + 1 per pixel
DETECTIONS = "/perception/detections"
HUMAN = "/perception/human"
DETECTOR = "/perception/detector"
PLANNED_PATH = "/planning/path"  # leg, waypoints
GRASP_DECISION = "/grasp/decision"  # every grasp-policy decision: command, reason, and a checked policy's parts
# Mission
STATE = "/mission/state"  # state machine transitions
EVENT = "/mission/event"  # kind: collision, gripper, setpoint_clamped, target_located, released
METRICS = "/metrics"
SUMMARY = "/mission/summary"
# Simulator truth (never used for decisions)
TRUTH_PERSON = "/truth/person"  # per control tick: p_xy, yaw
TRUTH_BYSTANDER = "/truth/bystander"  # per control tick, when a second person is in the scene: p_xy
TRUTH_VEHICLE = "/truth/vehicle"  # per control tick: the true p_world, yaw (telemetry has the estimate)
TRUTH_KEYPOINTS = "/truth/person_keypoints"
TRUTH_OBJECTS = "/truth/objects"
TRUTH_TARGET = "/truth/target"  # the target's true position when the mission located it
TRUTH_HANDOVER = "/truth/handover"  # the person's true position and heading at the release
TRUTH_GRASP = "/truth/grasp"  # at each grasp decision: whether the target truly was in the capture zone
# Foxglove's native views, derived by record/foxglove_views.py from the above as they are logged
TF = "/tf"  # foxglove.FrameTransforms every tick: world -> base_link -> camera, gripper
CALIBRATION = "/camera/calibration"  # foxglove.CameraCalibration, frame_id camera
ANNOTATIONS = "/camera/annotations"  # foxglove.ImageAnnotations: detection boxes on /camera/rgb
SCENE = "/scene"  # foxglove.SceneUpdate: room, table, objects, person, paths, capture zone, drone
LOG = "/log"  # foxglove.Log: mission states and events
VIEWS = frozenset({TF, CALIBRATION, ANNOTATIONS, SCENE, LOG})  # derived for display; no reader needs them
