# Secondary path of the feedback AVC (pan, tilt), made by:
#   pantilt identify --frame-rate 10 --force
format: pantilt_control/secondary-path-1
sample_rate_hz: 10.0
axes:
  pan:
    format: pantilt_control/arx-1
    sample_rate_hz: 10.0
    a:
    - 0.03200866194446532
    - 0.00833128097343755
    - -0.003167550905116
    b:
    - 0.28499663521466984
    - 0.6601283219584919
    - 0.0919367001579302
    delay: 2
    fit_percent: 99.13078776824908
    whiteness: 0.9
    created: '2026-12-14T04:57:15Z'
    method: 'in-process harness, PRBS ±0.01 rad on the joint-angle reference (hold
      1, 150 s), frame rate 10 Hz, delay 1 frame(s), inner loop kp=400 kd=28 interpolation=linear,
      render=False, seed 0; command: pantilt identify --frame-rate 10 --force'
    extra:
      criterion: mdl
      samples: 1500
      estimation_fit_percent: 97.449
  tilt:
    format: pantilt_control/arx-1
    sample_rate_hz: 10.0
    a:
    - 0.05801556889550449
    - 0.005076068063237682
    - -0.0025836238904690064
    b:
    - 0.2856233554971931
    - 0.6674658838750713
    - 0.10768057257865196
    delay: 2
    fit_percent: 99.14721349757488
    whiteness: 1.0
    created: '2026-12-14T04:57:16Z'
    method: 'in-process harness, PRBS ±0.01 rad on the joint-angle reference (hold
      1, 150 s), frame rate 10 Hz, delay 1 frame(s), inner loop kp=400 kd=28 interpolation=linear,
      render=False, seed 0; command: pantilt identify --frame-rate 10 --force'
    extra:
      criterion: mdl
      samples: 1500
      estimation_fit_percent: 97.547
