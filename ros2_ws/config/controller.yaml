# Parameters of the `controller` node (pantilt_control/controller_node.py); see docs/avc.md.
# Law parameters (asc.*, avc.*, inner.*) are NOT listed: their defaults come from `preset`, and a value
# written here would override the preset. Override one like this:
#   controller:
#     ros__parameters:
#       avc: {step_size: 0.05}
#       inner: {kp: 400.0, kd: 28.0}
controller:
  ros__parameters:
    controller: asc                 # asc | avc | off (switchable at run time)
    preset: default                 # default | paper (| fixed_basis for the ASC); read-only
    enabled: true                   # also the ~/enable service (std_srvs/SetBool)
    # SCHED_FIFO priority of every thread of the process (1-99; 0: the default scheduler); read-only.
    # Graph runs and sim_closed_loop.py give 50 (docs/latency.md, section 8).
    thread_priority: 0
    # AVC secondary path: relative names are looked up in $PANTILT_WS/config, then share/pantilt_control/config.
    # It must have been identified at frame_rate_hz (avc_secondary_path_100hz.yaml for 100 frames/s).
    model_file: avc_secondary_path_10hz.yaml
    frame_rate_hz: 10.0             # Hz
    image_sign: [1.0, -1.0]         # x̃ = image_sign · eq.-5 angles (docs/architecture.md)
    input_timeout_s: 0.5            # s; older vision / joint states are stale ⇒ safe output
    diagnostics_rate_hz: 1.0        # Hz
