# The demo (`make demo`): both axes shaken at 0.6 Hz, 2° each (the paper's Fig. 7 case), 20 s with the
# motors off, then the adaptive sliding controller on for 40 s; the live node graph in lock-step.
name: demo
seed: 1
description: "both axes at 0.6 Hz, control off then ASC on (paper Table 2, Figs. 7-8)"
phases: {off_s: 20, on_s: 40, window_s: 15}
disturbance:
  yaw: [{amplitude_deg: 2.0, frequency_hz: 0.6, phase_deg: 0}]
  pitch: [{amplitude_deg: 2.0, frequency_hz: 0.6, phase_deg: 0}]
  ramp_s: 2.0
camera: {rate_hz: 10, delay_frames: 1, focal_px: 800}
controller: {type: asc, preset: default}
