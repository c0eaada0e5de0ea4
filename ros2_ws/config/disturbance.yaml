# Defaults of the stewart_disturbance `disturbance` node (the paper's two-axis 0.6 Hz case, 2° per tone).
# Named presets of the paper's cases: config/disturbance/*.yaml (use one instead of this file, or after it).
# Geometry and limits of the platform: docs/stewart.md.
/**:
  ros__parameters:
    rate_hz: 100.0
    lookahead_s: 0.25
    lookahead_step_s: 0.01
    autostart: true
    # SCHED_FIFO priority of every thread of the process (1-99; 0: the default scheduler); read-only.
    # Graph runs and sim_closed_loop.py give 50 (docs/latency.md, section 8).
    thread_priority: 0
    frame_id: stewart_home
    waveform: tones
    tones:
      axes: [yaw, pitch]
    ramp_in_s: 2.0
    ramp_out_s: 2.0
    start_s: 0.0
    stop_s: 0.0            # 0: run until ~/stop
    check_horizon_s: 120.0
    yaw:
      amplitudes_deg: [2.0]
      frequencies_hz: [0.6]
      phases_deg: [0.0]
    pitch:
      amplitudes_deg: [2.0]
      frequencies_hz: [0.6]
      phases_deg: [0.0]
    stewart:
      base_radius_m: 0.30
      top_radius_m: 0.20
      base_half_angle_deg: 10.0
      top_half_angle_deg: 10.0
      home_height_m: 0.35
      leg_min_m: 0.36
      leg_max_m: 0.44
      leg_speed_max_mps: 0.10
