# Secondary path of the feedback AVC (pan, tilt), made by:
#   pantilt identify --frame-rate 100 --force
format: pantilt_control/secondary-path-1
sample_rate_hz: 100.0
axes:
  pan:
    format: pantilt_control/arx-1
    sample_rate_hz: 100.0
    a:
    - -0.6577561813869078
    - -0.3869583902095266
    - -0.11285319993560336
    - 0.1469494602453811
    - 0.23680653966114662
    - -0.07782188000864342
    b:
    - 0.03134621172956008
    - 0.036431149591183896
    - 0.03475499937834146
    - 0.02305854316270959
    - 0.009183230611736268
    - 0.010795084862099052
    delay: 3
    fit_percent: 98.25262831449774
    whiteness: 0.65
    created: '2026-12-14T04:05:16Z'
    method: 'in-process harness, PRBS ±0.01 rad on the joint-angle reference (hold
      5, 150 s), frame rate 100 Hz, delay 1 frame(s), inner loop kp=400 kd=28 interpolation=linear,
      render=False, seed 0; command: pantilt identify --frame-rate 100 --force'
    extra:
      criterion: mdl
      samples: 15000
      estimation_fit_percent: 98.238
  tilt:
    format: pantilt_control/arx-1
    sample_rate_hz: 100.0
    a:
    - -0.6560422614626459
    - -0.3811350032164353
    - -0.12292096366288993
    - 0.14309377910110754
    - 0.24825661794046655
    - -0.0823071116646806
    b:
    - 0.031450458945969206
    - 0.03630843063703167
    - 0.034966139445667635
    - 0.02346662981362947
    - 0.008924652979065363
    - 0.011047735996864665
    delay: 3
    fit_percent: 98.2639986395076
    whiteness: 0.65
    created: '2026-12-14T04:05:17Z'
    method: 'in-process harness, PRBS ±0.01 rad on the joint-angle reference (hold
      5, 150 s), frame rate 100 Hz, delay 1 frame(s), inner loop kp=400 kd=28 interpolation=linear,
      render=False, seed 0; command: pantilt identify --frame-rate 100 --force'
    extra:
      criterion: mdl
      samples: 15000
      estimation_fit_percent: 98.266
