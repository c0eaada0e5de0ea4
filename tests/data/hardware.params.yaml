# Parameters of the hardware node in the golden run (tests/data/regenerate.py)
/hardware:
  ros__parameters:
    autostart: false
    backend: sim
    camera:
      background_level: 235
      delay_frames: 1
      extra_delay_s: 0.0
      focal_px: 300.0
      frame_rate_hz: 10.0
      height: 180
      jitter_s: 0.0
      noise_std: 8.0
      position_jitter_px: 0.05
      target_distance_m: 2.0
      target_level: 20
      target_motion_amplitude:
      - 0.0
      - 0.0
      target_motion_frequency_hz: 0.0
      target_offset:
      - 0.0
      - 0.0
      target_radius_m: 0.05
      width: 240
    clock_period_s: 0.01
    diagnostics_period_s: 1.0
    frame_id: camera_optical_frame
    integration_step_s: 0.001
    joint_state_rate_hz: 100.0
    lockstep: true
    lockstep_base_motion: true
    lockstep_joint_states: false
    lockstep_timeout_s: 5.0
    real_time_factor: 0.0
    rig:
      accel_full_scale: 20.0
      actuator_lag_s: 0.01
      coupling_actuator: 0.1
      coupling_base: 0.15
      dac_bits: 12
      friction: 0.5
      m:
      - 2132.0
      - 79100.0
      rvdt_noise_rad: 0.0
      rvdt_resolution_rad: 0.0
    safety:
      command_timeout_s: 0.3
      position_max:
      - 0.6
      - 0.6
      position_min:
      - -0.6
      - -0.6
    seed: 1
    sim_time: true
    start_type_description_service: true
    use_sim_time: false
