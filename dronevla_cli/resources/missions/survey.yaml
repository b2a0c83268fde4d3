# yaml-language-server: $schema=./mission.schema.json
# Survey the table and report what is on it; no grasp.
name: survey
description: Take off, survey the table from several views, report every object seen with its position, return and land.
task: survey
phases: [preflight, takeoff, survey, return, land]
altitudes: {takeoff_m: 1.5, survey_m: 1.7, transit_m: 1.3}
survey_views: 3
