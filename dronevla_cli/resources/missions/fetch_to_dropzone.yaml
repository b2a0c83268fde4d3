# yaml-language-server: $schema=./mission.schema.json
# Fetch the object named in the prompt and put it down at a named place (default: the dropzone).
name: fetch_to_dropzone
description: Survey the table, fetch the named object, set it down at a named place, return and land.
task: fetch_to_place
place: dropzone
phases: [preflight, takeoff, survey, locate, plan, approach, grasp, deliver, return, land]
altitudes: {takeoff_m: 1.5, survey_m: 1.7, transit_m: 1.3}
safety: {clearance_m: 1.0, failsafe: land}
retries: {grasp: 3, reacquire: 2, resurvey: 1}
