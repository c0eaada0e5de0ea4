# Band-limited random base motion (a JONSWAP-like sea spectrum peaking at 0.3 Hz), 1° RMS per axis.
name: sea-state
seed: 7
description: "random sea-state base motion, 1° rms, peak 0.3 Hz, on both axes"
phases: {off_s: 30, on_s: 90, window_s: 30}
disturbance:
  yaw: [{kind: sea, rms_deg: 1.0, peak_frequency_hz: 0.3, gamma: 3.3, n_tones: 48, f_min_hz: 0.15, f_max_hz: 0.8}]
  pitch: [{kind: sea, rms_deg: 1.0, peak_frequency_hz: 0.3, gamma: 3.3, n_tones: 48, f_min_hz: 0.15, f_max_hz: 0.8}]
  ramp_s: 2.0
  seed: 7
controller: {type: asc, preset: default}
