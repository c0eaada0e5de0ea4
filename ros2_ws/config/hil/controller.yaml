# The `controller` node on the Dynamixel rig (ros2_ws/launch/hil.py): the laws of the default presets, given
# the rig's nominal inertia and servo (docs/hardware.md, "Controllers on the Dynamixel rig"). Layered over
# ros2_ws/config/controller.yaml.
controller:
  ros__parameters:
    asc:
      m_hat0: [102.9, 104.8]          # 1/inertia of the rig, rad/s^2 per N.m (rigs.RIGS['dynamixel-xm430'])
      m_lower: [30.0, 30.0]
      eta: 3.0                        # the gear friction (b = 4.77 1/s) wants twice the default's loop gain
      model_damping: 4.77             # 1/s
      model_actuator_lag_s: 0.001     # s, the servo's current loop
      # No D/A modulator in the controller: the hardware node dithers the torque onto the servos' Goal Current
      # codes (4.795 mN.m each) where it writes them (torque_dither, which hil.py turns on with the ASC). The
      # controller's modulator could not know when its codes reach the bus: 26 dB on the live graph against
      # 53 dB with the hardware's dither (docs/hardware.md, third series).
      dac_bits: 0
      # The ASC's stiffness below the tone is eta*lambda/phi (1.5 1/s^2 with lambda 0.5): a torque error of
      # 0.02 mN.m that wanders over seconds (0.4 % of a code) cost it 28 dB in-process. lambda 1 and the
      # constant basis term adapting 10 times faster: 46 dB with that error, 56.4 dB without it.
      sliding_lambda: 1.0
      constant_q_ratio: 10.0
      torque_limit: [5.7, 5.7]        # N.m
      # the d-hat term follows the basis at 200 Hz between frames: a lost or late frame (the live loop loses
      # some) holds only the feedback terms (in-process, 3 lost frames: 45 dB instead of 28.5; docs/hardware.md)
      inner_feedforward: true
    avc:
      # (0.32 mrad)^2: the Newton-LMS's absolute floor of delta. At the default 1e-9 rad^2, below the power of
      # the encoder's and the camera's quantisation noise, an axis without base motion (pitch in a yaw-only
      # case: this rig has no coupling) adapted to noise and burst to +-1.2 deg 30 s after switch-on
      # (in-process: pitch 0.26 deg RMS, yaw 42.6 dB; with 1e-7: pitch 0.000 deg, yaw 42.8 dB). docs/hardware.md
      regularisation: 1.0e-7
    inner:
      m_nominal: [102.9, 104.8]
      coupling_nominal: 0.0
      accel_limit: 500.0              # rad/s^2 (5.7 N.m x 103 = 587 at the current limit)
    model_file: avc_secondary_path_dynamixel_xm430_10hz.yaml
