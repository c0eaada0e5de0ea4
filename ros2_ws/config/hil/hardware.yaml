# The `hardware` node on the emulated Dynamixel rig (ros2_ws/launch/hil.py; docs/hardware.md). The same
# file serves real servos: set dynamixel.port (hil.py sets it to the emulator's link), check ids, direction
# and zero_offset_rad on the rig, and keep the torque limit at or below the servos' Current Limit.
hardware:
  ros__parameters:
    backend: dynamixel            # read-only
    autostart: false              # hil.py configures and activates it once the bus is there
    # torque_dither (read-only): set by hil.py (--torque-dither: on with the ASC) and by the scenarios
    # (rig.torque_dither); on real servos too, with the ASC (docs/hardware.md, third series)
    # A dithered code is held at least 10 ms: each change of code reaches the servo with the jitter of the
    # host and its serial port, times one code (4.8 mN.m); fewer changes, +6 dB through the bus with the
    # ASC (docs/hardware.md, fifth series). Only with torque_dither.
    torque_dither_hold_s: 0.01
    joint_state_rate_hz: 200.0    # one GroupSyncRead + one GroupSyncWrite per sample
    dynamixel:
      baud_rate: 1000000
      ids: [1, 2]                 # [pan, tilt]
      model: auto                 # from the ping's model number (XM430-W350 on the emulator)
      direction: [1, 1]
      zero_offset_rad: [3.141592653589793, 3.141592653589793]   # position 2048 = joint angle 0
      return_delay_us: 0
      # On the emulated rig only (real servos: the defaults, 0.1 s / 3 cycles / 2 ms). The emulator shares
      # this VM's two cores with the nodes, and the VM its host: the whole machine stalls now and then
      # (stalls of 45 ms once or twice a minute and of 230-300 ms now and then were measured), and its
      # replies come late in bursts: 5-10 ms late for 100-200 ms within 3 s of activate in 2-3 of 6 starts
      # (`bus_late`, `bus_late_max_ms` on its /diagnostics), plus host-side timeouts with the emulator on
      # time (the pty's kernel worker); docs/hardware.md. A 5 ms margin latched a bus fault in half the
      # starts. Here a killed node stops the servos within 0.5 s, a reply may be 20 ms late, and a fault
      # latches after 20 failed cycles of 20.6 ms (wire time + margin): about 0.4 s without a reply.
      bus_watchdog_s: 0.5
      timeout_margin_s: 0.02
      error_limit: 20
    safety:
      torque_limit: [5.7, 5.7]    # N.m, just under K_t x the Current Limit (1193 x 2.69 mA x 1.783 N.m/A)
      position_min: [-0.6, -0.6]
      position_max: [0.6, 0.6]
      command_timeout_s: 0.3
