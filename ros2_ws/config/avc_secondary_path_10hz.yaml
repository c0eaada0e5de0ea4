# Secondary path of the feedback AVC (pan, tilt), made by:
#   pantilt identify --frame-rate 10 --force
format: pantilt_control/secondary-path-1
sample_rate_hz: 10.0
axes:
  pan:
    format: pantilt_control/arx-1
    sample_rate_hz: 10.0
    a:
    - -0.5710889911463738
    - 0.1817986266443798
    - -0.02805221436861872
    b:
    - 0.2722446233813098
    - 0.5053551372621157
    - -0.25390225559050444
    - 0.06299953833099674
    delay: 2
    fit_percent: 97.20044147976334
    whiteness: 0.95
    created: '2026-12-14T04:05:10Z'
    method: 'in-process harness, PRBS ±0.01 rad on the joint-angle reference (hold
      1, 150 s), frame rate 10 Hz, delay 1 frame(s), inner loop kp=400 kd=28 interpolation=linear,
      render=False, seed 0; command: pantilt identify --frame-rate 10 --force'
    extra:
      criterion: mdl
      samples: 1500
      estimation_fit_percent: 89.84
  tilt:
    format: pantilt_control/arx-1
    sample_rate_hz: 10.0
    a:
    - -0.5100776411758519
    - 0.25390136283348247
    - -0.04392353116666663
    - 0.014441716015806356
    b:
    - 0.26952525685623585
    - 0.5230201801764063
    - -0.19309905153270243
    - 0.10972537362362106
    delay: 2
    fit_percent: 97.00562701374896
    whiteness: 0.8
    created: '2026-12-14T04:05:10Z'
    method: 'in-process harness, PRBS ±0.01 rad on the joint-angle reference (hold
      1, 150 s), frame rate 10 Hz, delay 1 frame(s), inner loop kp=400 kd=28 interpolation=linear,
      render=False, seed 0; command: pantilt identify --frame-rate 10 --force'
    extra:
      criterion: mdl
      samples: 1500
      estimation_fit_percent: 90.132
