# Preset pitch-0.6: pitch alone at 0.6 Hz (Tables 1 and 3); 2 deg per tone (the paper states no amplitude), zero phases.
# The paper's Section 4 / Tables 1-4. A params file of the disturbance node: use it alone or after
# ros2_ws/config/disturbance.yaml (tones.axes makes the axes it does not list stand still).
/**:
  ros__parameters:
    waveform: tones
    tones:
      axes: [pitch]
    pitch:
      amplitudes_deg: [2.0]
      frequencies_hz: [0.6]
      phases_deg: [0.0]
