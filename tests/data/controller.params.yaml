# Parameters of the controller node in the golden run (tests/data/regenerate.py)
/controller:
  ros__parameters:
    asc:
      adapt_mass: false
      adapt_weights: true
      basis: adaptive
      constant_q_ratio: 1.0
      dac_bits: 12
      dac_full_scale:
      - 0.009380863039399626
      - 0.00025284450063211124
      delta: 0.0
      derivative_tau_s: 0.0
      eta: 1.5
      # added after the run, as it ran: these parameters came later (2026-12-25) with other defaults
      freq_change_ratio: 0.0
      inner_feedforward: false
      lost_hold_hz: 0.0
      freq_drop_after: 5
      freq_max_gap_s: 1.0
      freq_max_hz: 1.2
      freq_max_incoherence: 0.4
      freq_min_amplitude_rad: 0.0002
      freq_min_hz: 0.08
      freq_min_persistence: 10
      freq_min_purity_db: 10.0
      freq_min_span_s: 6.0
      freq_relative_amplitude: 0.03
      freq_update_s: 1.0
      freq_window_s: 20.0
      fundamental_hz: 0.1
      gap_frames: 3.0
      loop_delay_frames: 1.0
      m_hat0:
      - 2132.0
      - 79100.0
      m_lower:
      - 500.0
      - 20000.0
      model_actuator_lag_s: 0.01
      model_damping: 0.5
      n_terms: 15
      phi: 1.0
      q_inv: 0.2
      regressor: filtered
      relock_eta: 1.5
      relock_lambda: 1.5
      relock_level_tau_s: 2.0
      relock_settle_rad: 0.0003
      relock_settle_ratio: 1.5
      relock_settle_samples: 5
      relock_timeout_s: 10.0
      rho_inv:
      - 4000000.0
      - 5500000000.0
      sigma_m: 0.0
      sigma_w: 0.0
      sliding_lambda: 0.5
      tone_slots: 4
      torque_limit:
      - 0.0
      - 0.0
    avc:
      adapt: true
      algorithm: newton
      baseline_frames: 50
      command_limit_rad: 0.2
      correlation_frames: 128
      divergence_floor_rad: 0.001
      divergence_ratio: 10.0
      divergence_weight_norm: 50.0
      leakage: 1.0e-06
      newton_regularisation: 1.0
      reference: model
      regularisation: 1.0e-09
      saturation_frames: 30
      step_size: 0.02
      tap_spacing: 0
      taps: 64
    controller: asc
    diagnostics_rate_hz: 1.0
    enabled: true
    frame_rate_hz: 10.0
    image_sign:
    - 1.0
    - -1.0
    inner:
      accel_limit: 20.0
      coupling_nominal: 0.1
      interpolation: linear
      kd: 28.0
      kp: 400.0
      m_nominal:
      - 2132.0
      - 79100.0
      reference_limit_rad: 0.35
    input_timeout_s: 0.5
    model_file: avc_secondary_path_10hz.yaml
    preset: default
    start_type_description_service: true
    use_sim_time: true
