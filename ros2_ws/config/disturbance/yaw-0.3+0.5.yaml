# Preset yaw-0.3+0.5: yaw alone at 0.3+0.5 Hz (Tables 1 and 3); 2 deg per tone (the paper states no amplitude), zero phases.
# The paper's Section 4 / Tables 1-4. A params file of the disturbance node: use it alone or after
# ros2_ws/config/disturbance.yaml (tones.axes makes the axes it does not list stand still).
/**:
  ros__parameters:
    waveform: tones
    tones:
      axes: [yaw]
    yaw:
      amplitudes_deg: [2.0, 2.0]
      frequencies_hz: [0.3, 0.5]
      phases_deg: [0.0, 0.0]
