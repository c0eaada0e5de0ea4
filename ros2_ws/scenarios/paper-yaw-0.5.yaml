# The paper's case 0.5 Hz, yaw alone (Tables 1 and 3); 2° per tone (the paper states no amplitude).
# `pantilt tables` runs it with each controller; `pantilt experiment` runs it as written.
name: paper-yaw-0.5
seed: 1
description: "paper Tables 1 and 3: 0.5 Hz on yaw alone"
phases: {off_s: 30, on_s: 90, window_s: 30}
disturbance:
  yaw: [{amplitude_deg: 2.0, frequency_hz: 0.5, phase_deg: 0}]
  pitch: []
  ramp_s: 2.0
rig: {m: [2132.0, 79100.0], friction: 0.5, actuator_lag_s: 0.01, dac_bits: 12,
      accel_full_scale: 20.0, coupling_base: 0.15, coupling_actuator: 0.10}
camera: {rate_hz: 10, delay_frames: 1, focal_px: 800, occlusions: []}
controller: {type: asc, preset: default, params: {}}
