# The target is hidden twice while control is on (a person walks past): the controller must hold safely
# and re-lock. Scored like any other run; target-lost time is reported.
name: occlusion
seed: 3
description: "both axes 0.5 Hz with two occlusions of 1.5 s and 3 s during control"
phases: {off_s: 30, on_s: 90, window_s: 30}
disturbance:
  yaw: [{amplitude_deg: 2.0, frequency_hz: 0.5}]
  pitch: [{amplitude_deg: 2.0, frequency_hz: 0.5}]
  ramp_s: 2.0
camera: {occlusions: [[45.0, 46.5], [70.0, 73.0]]}
controller: {type: asc, preset: default}
