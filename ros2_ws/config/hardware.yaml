# pantilt_hw `hardware` node (docs/simulator.md). Run:
#   python -m pantilt_hw.hardware_node --ros-args --params-file ros2_ws/config/hardware.yaml
# Values are the node's defaults (the reference rig of issue 3), written out so that a scenario or a
# launch can start from them. Everything but `backend` and `autostart` can be set at run time; values
# marked (live) apply at once, the others at the next configure (lifecycle cleanup + configure).
hardware:
  ros__parameters:
    backend: sim                  # read-only: sim (these) or dynamixel (ros2_ws/config/hil/hardware.yaml)
    autostart: true               # configure + activate at start (read-only)
    # SCHED_FIFO priority of every thread of the process (1-99; 0: the default scheduler); read-only.
    # Graph runs and sim_closed_loop.py give 50 (docs/latency.md, section 8).
    thread_priority: 0
    seed: 0                       # RVDT noise, image noise and delivery jitter
    # Time. sim_time false: paced by the wall clock, stamps are wall time. true: the node owns time and
    # publishes /clock every clock_period_s of sim time (run the other nodes with use_sim_time:=true).
    sim_time: false
    clock_period_s: 0.01
    real_time_factor: 0.0         # (live) sim_time: 0 = as fast as possible, else this multiple of real time
    # Lock-step (sim_time only): after each image (and each joint-state sample with
    # lockstep_joint_states) wait for /control/processed with its stamp, at most lockstep_timeout_s
    # (wall); lockstep_base_motion also waits for /stewart/base_motion to cover each sampled instant.
    lockstep: false
    lockstep_joint_states: false
    lockstep_base_motion: true
    lockstep_timeout_s: 1.0       # (live)
    integration_step_s: 0.001     # longest exact-ZOH step: latency of commands, watchdog and limits
    joint_state_rate_hz: 100.0    # /pantilt/joint_states and /sim/ground_truth, >= 100
    diagnostics_period_s: 1.0     # (live) wall time
    torque_dither: false          # read-only; dither the torque onto the amplifiers' grid (docs/hardware.md)
    torque_dither_hold_s: 0.0     # read-only; shortest hold of a dithered code, s (0: any write)
    frame_id: camera_optical_frame
    rig:                          # pantilt_hw.plant.RigParameters
      m: [2132.0, 79100.0]        # 1/inertia [pan, tilt], rad/s^2 per N.m (the paper's m_1, m_2)
      friction: 0.5               # b, 1/s
      actuator_lag_s: 0.01        # first-order torque lag
      dac_bits: 12                # 0 = ideal
      accel_full_scale: 20.0      # D/A full scale, rad/s^2 of camera acceleration (torque FS = this/m_k)
      coupling_base: 0.15         # c_d
      coupling_actuator: 0.10     # c_u
      rvdt_noise_rad: 0.0
      rvdt_resolution_rad: 0.0
      rate_resolution_rad_s: 0.0  # joint-rate quantum (0 = the true rate)
      # A servo rig (ros2_ws/config/rigs/dynamixel-xm430.yaml): the servo's current quantiser replaces the D/A
      # servo_torque_lsb_nm: [0.0048, 0.0048]     # N.m per Goal Current code (K_t x current LSB); dac_bits 0
      # servo_torque_limit_nm: [5.72, 5.72]       # K_t x Current Limit
    camera:                       # pantilt_hw.scene.CameraParameters + camera_timing.CameraTiming
      width: 640
      height: 480
      focal_px: 800.0
      # principal_point: [319.5, 239.5]   # unset = image centre
      target_distance_m: 2.0
      target_radius_m: 0.05       # 20 px disc
      background_level: 235
      target_level: 20
      noise_std: 8.0              # gray levels
      position_jitter_px: 0.05    # with noise_std 8: tracker centroid noise ~0.05 px
      frame_rate_hz: 10.0         # the paper's
      delay_frames: 1             # the paper's vision delay: delivered one frame after exposure
      extra_delay_s: 0.0
      jitter_s: 0.0
      # occlusions: [30.0, 32.0, 70.0, 70.5]   # [start_s, end_s, ...] target hidden; unset = none
      target_offset: [0.0, 0.0]               # rad [yaw, pitch]
      target_motion_amplitude: [0.0, 0.0]     # rad
      target_motion_frequency_hz: 0.0
    safety:                       # pantilt_hw.safety.SafetyLimits (live)
      # torque_limit: [0.00938, 0.000253]     # N.m; unset = the D/A full scale (sim)
      position_min: [-0.6, -0.6]  # rad
      position_max: [0.6, 0.6]
      command_timeout_s: 0.3      # 3 periods of the 10 Hz control loop
