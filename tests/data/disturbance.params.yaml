# Parameters of the disturbance node in the golden run (tests/data/regenerate.py)
/disturbance:
  ros__parameters:
    autostart: true
    check_horizon_s: 120.0
    chirp:
      amplitude_deg: 2.0
      amplitude_m: 0.01
      axes:
      - yaw
      duration_s: 60.0
      f0_hz: 0.1
      f1_hz: 1.0
      method: linear
    frame_id: stewart_home
    lookahead_s: 0.25
    lookahead_step_s: 0.01
    pitch:
      amplitudes_deg:
      - 2.0
      frequencies_hz:
      - 0.6
      phases_deg:
      - 0.0
    ramp_in_s: 2.0
    ramp_out_s: 2.0
    rate_hz: 100.0
    replay:
      angle_unit: deg
      axes:
      - pitch
      - yaw
      file: ''
      time_column: t
    sea:
      axes:
      - pitch
      - yaw
      f_max_hz: 0.0
      f_min_hz: 0.0
      gamma: 1.0
      n_tones: 64
      peak_frequency_hz: 0.3
      rms_deg: 1.0
      rms_m: 0.005
      seed: 0
    start_s: 0.0
    start_type_description_service: true
    stewart:
      base_half_angle_deg: 10.0
      base_radius_m: 0.3
      home_height_m: 0.35
      leg_max_m: 0.44
      leg_min_m: 0.36
      leg_speed_max_mps: 0.1
      top_half_angle_deg: 10.0
      top_radius_m: 0.2
    stop_s: 0.0
    tones:
      axes:
      - yaw
      - pitch
    use_sim_time: true
    waveform: tones
    yaw:
      amplitudes_deg:
      - 2.0
      frequencies_hz:
      - 0.6
      phases_deg:
      - 0.0
