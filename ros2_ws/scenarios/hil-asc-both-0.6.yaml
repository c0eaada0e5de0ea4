# The paper's case 0.6 Hz on both axes (Tables 2 and 4, Fig. 7) with the ASC, on the emulated Dynamixel pan/tilt
# (two XM430-W350, rigs.RIGS["dynamixel-xm430"]) through the serial bus, with --graph.
# In-process (or with rig.backend: sim) it runs the same rig in the simulator, for comparison.
name: hil-asc-both-0.6
seed: 1
description: "0.6 Hz on both axes (Tables 2 and 4, Fig. 7), ASC, emulated Dynamixel rig"
phases: {off_s: 20, on_s: 60, window_s: 20}
disturbance:
  yaw: [{amplitude_deg: 2.0, frequency_hz: 0.6, phase_deg: 0}]
  pitch: [{amplitude_deg: 2.0, frequency_hz: 0.6, phase_deg: 0}]
  ramp_s: 2.0
rig:
  backend: dynamixel-emulated
  joint_state_rate_hz: 200.0
  torque_dither: true                # the hardware node dithers onto the Goal Current codes (docs/hardware.md)
  torque_dither_hold_s: 0.01         # each code held >= 10 ms (docs/hardware.md, fifth series)
  m: [102.9, 104.8]
  friction: 4.77
  actuator_lag_s: 0.001
  dac_bits: 0
  coupling_base: 0.0
  coupling_actuator: 0.0
  rvdt_resolution_rad: 0.0015339807878856412
  rate_resolution_rad_s: 0.023980823922402087
  servo_torque_lsb_nm: [0.0047952173913043475, 0.0047952173913043475]
  servo_torque_limit_nm: [5.720694347826087, 5.720694347826087]
camera: {rate_hz: 10, delay_frames: 1, focal_px: 800, occlusions: []}
controller:
  type: asc
  preset: default
  params:
    m_hat0: [102.9, 104.8]            # the rig's nominal 1/inertia, rad/s^2 per N.m
    m_lower: [30.0, 30.0]
    sliding_lambda: 1.0               # stiffer at low frequency: a torque bias of 0.4 % of a code cost 28 dB
    constant_q_ratio: 10.0            # with lambda 0.5 and ratio 1 (docs/hardware.md, third series)
    eta: 3.0                          # docs/hardware.md, "Controllers on the Dynamixel rig"
    model_damping: 4.77
    model_actuator_lag_s: 0.001
    dac_bits: 0                       # no modulator here: the hardware node dithers where it writes
    torque_limit: [5.7, 5.7]
    inner_feedforward: true           # as ros2_ws/config/hil/controller.yaml
