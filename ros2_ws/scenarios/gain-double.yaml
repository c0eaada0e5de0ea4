# Plant-gain mismatch: the rig's m = 1/I is twice what the controller assumes (a lighter payload).
name: gain-double
seed: 5
description: "true m = 2 × nominal on both axes, 0.5 Hz on both"
phases: {off_s: 30, on_s: 90, window_s: 30}
disturbance:
  yaw: [{amplitude_deg: 2.0, frequency_hz: 0.5}]
  pitch: [{amplitude_deg: 2.0, frequency_hz: 0.5}]
  ramp_s: 2.0
rig: {m: [4264.0, 158200.0]}
controller: {type: asc, preset: default}
