# A 100 frames/s camera (one-frame delay = 10 ms) on the paper's two-axis 0.6 Hz case.
name: fast-camera
seed: 6
description: "both axes 0.6 Hz, 100 Hz camera"
phases: {off_s: 30, on_s: 90, window_s: 30}
disturbance:
  yaw: [{amplitude_deg: 2.0, frequency_hz: 0.6}]
  pitch: [{amplitude_deg: 2.0, frequency_hz: 0.6}]
  ramp_s: 2.0
camera: {rate_hz: 100, delay_frames: 1}
rig: {joint_state_rate_hz: 1000}
controller: {type: asc, preset: default}
