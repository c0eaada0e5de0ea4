# Tones that are not harmonics of the paper's 0.1 Hz fundamental: 0.37 Hz on yaw, 0.37 + 0.83 Hz on pitch.
# The paper's fixed basis cannot represent them; the shipped ASC places its basis on estimated frequencies.
name: off-harmonic
seed: 2
description: "off-harmonic tones 0.37 Hz (yaw) and 0.37 + 0.83 Hz (pitch), 2° each"
phases: {off_s: 30, on_s: 90, window_s: 30}
disturbance:
  yaw: [{amplitude_deg: 2.0, frequency_hz: 0.37, phase_deg: 0}]
  pitch: [{amplitude_deg: 2.0, frequency_hz: 0.37, phase_deg: 40}, {amplitude_deg: 2.0, frequency_hz: 0.83, phase_deg: 0}]
  ramp_s: 2.0
controller: {type: asc, preset: default}
