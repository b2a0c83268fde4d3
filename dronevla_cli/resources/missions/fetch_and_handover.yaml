# yaml-language-server: $schema=./mission.schema.json
# Fetch the object named in the prompt and hand it to the person (the paper's mission).
name: fetch_and_handover
description: Survey the table, fetch the named object, hand it over in front of the person at chest height, return and land.
task: fetch_to_person
phases: [preflight, takeoff, survey, locate, plan, approach, grasp, deliver, handover, return, land]
altitudes: {takeoff_m: 1.5, survey_m: 1.7, transit_m: 1.3}
speeds: {cruise_m_s: 0.6, approach_m_s: 0.25, survey_yaw_rate_rad_s: 0.6, climb_m_s: 0.5}
handover:
  distance_m: 0.7            # the paper's 0.6-0.8 m in front of the person
  chest_height_m: 1.15       # the paper's 1.0-1.3 m
  release_reach_m: 0.1
  on_timeout: keep_and_return
safety:
  clearance_m: 1.0           # to the person, outside the handover
  plan_margin_m: 0.15
  geofence_margin_m: 0.4
  table_margin_m: 0.3
  battery_reserve_frac: 0.25
  link_degraded_s: 0.5       # hold position while telemetry is this late
  link_timeout_s: 3.0        # then failsafe (the autopilot's own GCS failsafe is at 5 s)
  detection_stale_s: 1.5
  failsafe: land             # the link lost: the autopilot lands in place (a return would fly blind)
planning: {grid_resolution_m: 0.05, search: jps}   # the global planner's cells (the paper's 5 cm) and search
retries: {grasp: 3, reacquire: 2, resurvey: 1}
timeouts_s:
  preflight: 5
  takeoff: 15
  survey: 40
  locate: 5
  plan: 5
  approach: 40
  grasp: 20
  deliver: 45
  handover: 30
  handover_release: 8
  reacquire: 6
  back_off: 8
  hold: 10
  failsafe: 30
  return: 45
  land: 20
survey_views: 2
max_mission_s: 300
