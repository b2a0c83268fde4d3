# Platform definition: which backend flies, at what rates, with which camera, vehicle and gripper.
# Every key is optional (the defaults are these values); unknown keys are rejected.
backend: sim                 # sim: the built-in MuJoCo simulation
world: worlds/lab.yaml       # relative to this file
# log_dir: logs             # relative to this file; unset: $DRONEVLA_LOG_DIR, else ./logs where you run
rates:
  control_hz: 50             # mission loop and setpoint stream (20-50 Hz)
  perception_hz: 15          # camera frames while a phase needs perception (the paper's 15-20 Hz)
  physics_hz: 250            # must be a whole multiple of control_hz (PX4 runs its rate loop at 250 Hz+)
camera:                      # RealSense D435-like RGB-D, depth aligned to colour
  type: sim
  width: 320
  height: 240
  fovy_deg: 58.0
  depth_range_m: [0.1, 6.0]    # D435 min-Z is about 0.1 m at low resolution
  mount: {offset_m: [0.05, 0.0, 0.02], pitch_down_deg: 15.0}   # body FLU; behind the gripper so a held object is in view
vehicle:                     # a ~1 kg quadrotor (250 mm class) with its gripper
  mass_kg: 1.0
  arm_length_m: 0.12
  body_radius_m: 0.2
  max_thrust_per_motor_n: 6.0
  max_speed_m_s: 1.5
  max_tilt_deg: 25.0
  battery: {endurance_s: 600.0, initial_frac: 1.0}
gripper:                     # forward-mounted 1-DOF parallel gripper
  offset_m: [0.24, 0.0, -0.06]   # grasp point, body FLU
  max_opening_m: 0.14
  finger_length_m: 0.07
  close_time_s: 0.4
  capture_zone: {forward_m: [-0.035, 0.035], lateral_m: 0.03, vertical_m: 0.04}
perception:
  detector: {type: oracle}          # in the sim: its errors are the realism profile's (realism.detection)
  pose_estimator: {type: sim}       # in the sim: its errors are the realism profile's (realism.pose)
  grasp_policy: {type: vla, runtime: auto, veto: true, confirm_frames: 2}   # TinyVLA checked by geometry; or {type: geometric}
realism:                     # the sim's error models (config/realism.py); `--realism NAME` picks another
  profile: paper             # the default: the paper's indoor setting (below); `eval --trials 100 --seed 0 --faults none`
                             # delivers 99 or more of 100 with it (README). ideal (built in): the perfect world, for debugging
  profiles:
    paper: &paper
      description: the paper's indoor setting, every figure from a cited real reference
      estimation:              # the paper's overhead Vicon, relayed to the autopilot's estimator
        rate_hz: 100           # Vicon's usual real-time rate (the paper gives none)
        latency_s: 0.010       # optical mocap to the control host: 6-7 ms measured (Qualisys, ETH Zurich); + the relay
        noise_m: 0.001         # Vicon: static error 0.15 mm, dynamic under 2 mm (Merriaux et al., Sensors 17(7):1591, 2017)
        noise_yaw_deg: 0.15    # derived: 1 mm over a 0.2 m marker base, averaged over 4 markers
      dynamics:
        drag_per_s: [0.54, 0.39, 0.0]   # linear rotor drag, body x, y, z: Faessler et al., RA-L 2018's identified d_x, d_y as we recall them (not re-checked); d_z ~ 0
        thrust_spread: 0.02    # assumed (no datasheet gives it): a matched motor and propeller set, 1 sigma
        turbulence_w20_m_s: 0.5   # Dryden, MIL-F-8785C low altitude scaled down: sigma_u 0.10 m/s, room air (ASHRAE 55: < 0.2 m/s)
        battery_sag: 0.20      # (3.75 / 4.2)^2: a loaded LiPo near empty vs full (ArduPilot MOT_BAT_VOLT_MAX 4.2 V/cell)
      # --- perception (config/realism_perception.py) ---
      depth:                   # RealSense D435 (the paper's camera)
        base_m: 0.0            # the stereo formula alone; every reading is rounded to the D435's 1 mm depth unit
        stereo:                # RMS = z^2 * subpixel / (focal_px * baseline): Intel, "Tuning depth cameras for best performance" (rev 2.x)
          subpixel: 0.08       # that paper's typical D4xx subpixel RMS on a well-textured target
          baseline_m: 0.050    # D435 datasheet: 50 mm baseline
          focal_px: 424        # depth stream 848x480 (Intel's recommended D435 mode), HFOV 90 deg: 0.5*848/tan(45 deg); 15 mm RMS at 2 m, datasheet: <= 2% (40 mm) at 2 m
        edge_holes: true       # the stereo shadow beside near edges: its width is the disparity step, from the 50 mm baseline
        dark_level: 20         # our choice (no published figure): near-black surfaces (grey < 20/255) reflect little of the IR pattern
        dark_hole_rate: 0.5
      detection:               # Grounding DINO (Swin-T) on the ground station
        labels: description    # a box is named by the phrase it answers ("red cup"), never by an instance id
        box_noise_px: 1.5      # our estimate at 320x240 (Grounding DINO publishes AP, not per-box jitter)
        miss_rate: 0.05        # a large, clear object; Grounding DINO-T zero-shot COCO AP 48.4 (Liu et al. 2023, Table 2) counts all sizes
        false_positive_rate: 0.02   # per query and frame, weak-scored (below the 0.35-0.5 box threshold band)
        small_box_px: 6        # COCO small objects (< 32 px at ~640 px) score about half the AP of large ones (Liu et al. 2023, Table 2: AP_S vs AP_L)
        occlusion_miss: 0.5    # our choice: a half-hidden object is found about half as often
        confusion_rate: 0.03   # open-vocabulary detectors answer "red cup" with a red bowl: per frame and confusable object in view
        latency_s: 0.06        # the paper: perception runs at 15-20 Hz on the ground station (a frame done within ~60 ms)
      pose:                    # MediaPipe Pose Landmarker (BlazePose GHUM, full)
        lift: depth            # keypoint pixels lifted through the noisy depth, as the paper's pipeline does
        noise_px: 2.5          # BlazePose (Bazarevsky et al. 2020): PCK@0.2 97.2%; 0.2 torso at 3 m is ~7 px here, ~2.6 sigma
        miss_rate: 0.02        # our estimate: a person facing the camera in view
        back_miss_rate: 0.3    # MediaPipe's person detector keys on the face (MediaPipe Pose docs): from behind it finds people less
        max_range_m: 4.5       # MediaPipe Pose's model card: people within about 4 m of the camera; NOT the whole room: home to the far corner is 8.5 m, so the home scan can miss the person: the survey then sees them from its next view (README, realism profiles)
        latency_s: 0.035       # measured: 35 ms a 512x512 frame on a 2-core CPU (shared/NOTES.md, mediapipe 0.10.14)
      latency:                 # the paper's links: RealSense frames over Wi-Fi to the ground station, ROS 2 topics back
        transfer_s: 0.02       # our estimate: a 320x240 JPEG frame over 802.11ac, tens of ms
        return_s: 0.005        # our estimate: a small ROS 2 message back over the same link
    harsh:
      description: worse sensors and estimation, stronger disturbances, a busier person
      estimation:              # visual-inertial odometry instead of motion capture
        rate_hz: 30            # a VIO camera's frame rate
        latency_s: 0.050       # VIO front and back end on an embedded computer (tens of ms: Delmerico and Scaramuzza, ICRA 2018)
        noise_m: 0.005
        noise_yaw_deg: 0.3
        drift_per_m: 0.01      # about 1% of the distance flown (the EuRoC VIO benchmark, Delmerico and Scaramuzza, ICRA 2018)
        drift_yaw_deg_per_m: 0.1
      dynamics:
        drag_per_s: [0.54, 0.39, 0.0]   # the same airframe as `paper`
        thrust_spread: 0.05    # assumed: an unmatched, worn set
        turbulence_w20_m_s: 2.0   # Dryden scaled down: sigma_u 0.40 m/s, a draughty hall (an open door, HVAC outlets)
        battery_sag: 0.38      # (3.3 / 4.2)^2: down to ArduPilot's MOT_BAT_VOLT_MIN 3.3 V/cell under load
      # --- perception (config/realism_perception.py) ---
      depth:
        base_m: 0.002
        stereo: {subpixel: 0.15, baseline_m: 0.050, focal_px: 424}   # Intel's tuning paper: subpixel rises toward 0.1-0.2 on poor texture / light
        edge_holes: true
        dark_level: 40         # our choice: darker surfaces lose depth more often
        dark_hole_rate: 0.8
      detection:
        labels: description
        box_noise_px: 3.0      # twice the paper profile's
        miss_rate: 0.10
        false_positive_rate: 0.05
        small_box_px: 8
        occlusion_miss: 0.7
        confusion_rate: 0.08
        latency_s: 0.12        # Grounding DINO paper (Liu et al. 2023, appendix): Swin-T at 8.37 FPS on an A100
      pose:
        lift: depth
        noise_px: 4.0
        miss_rate: 0.05
        back_miss_rate: 0.5
        max_range_m: 4.0       # MediaPipe Pose's model card: within about 4 m
        latency_s: 0.05
      latency:
        transfer_s: 0.05       # a congested Wi-Fi link
        return_s: 0.01
    gps:                       # the paper's room and sensors, but the pose from a GNSS receiver: why the paper flew on mocap
      <<: *paper
      description: the paper's setting with a standard GNSS receiver instead of motion capture (it is not for indoor flight)
      estimation:              # u-blox NEO-M8N fused by the autopilot's EKF, altitude from the barometer
        rate_hz: 10            # the M8N's navigation rate for one constellation (u-blox NEO-M8 datasheet: up to 10 Hz)
        latency_s: 0.02        # the EKF predicts the delayed fix forward with the IMU: what it outputs is only slightly late
        noise_m: 0.05          # assumed: the fused estimate's short-term jitter
        bias_sigma_m: [2.1, 2.1, 0.3]   # horizontal: 2.5 m CEP (M8N datasheet) / 1.1774 = 2.1 m per axis; vertical: the baro's, assumed
        bias_tau_s: 60         # assumed: multipath and satellite geometry change over about a minute
