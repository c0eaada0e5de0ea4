# pantilt_vision `tracker` node (docs/vision.md). Run:
#   python -m pantilt_vision.tracker_node --ros-args --params-file ros2_ws/config/tracker.yaml
# Values here are the node's defaults, written out so that a scenario or a launch can start from them.
tracker:
  ros__parameters:
    # Centroid of eq. 2: `weighted` (each pixel weighs the fraction the target covers: 1 inside, 0 on the
    # screen, (B - gray)/(B - D) on the edge band; sub-pixel exact) or `binary` (the paper's 0/1
    # thresholded, negated image).
    mode: weighted
    # SCHED_FIFO priority of every thread of the process (1-99; 0: the default scheduler); read-only.
    # Graph runs and sim_closed_loop.py give 50 (docs/latency.md, section 8).
    thread_priority: 0
    # Threshold: `fixed` at threshold_level (8-bit gray), or `otsu` (histogram of every
    # otsu_subsample-th pixel; the frame is "lost" when Otsu's class means differ by < min_contrast).
    threshold_mode: fixed
    threshold_level: 128          # midway between the sim screen (235) and target (20)
    otsu_subsample: 4
    min_contrast: 20.0
    negate: true                  # dark target on a white screen
    # Found only when the area m00 lies in [min_area_px, max_area_px] and the blob keeps border_margin_px
    # from the image edge (the sim's 5 cm disc at 2 m, f = 800 px, is ~1257 px).
    min_area_px: 20.0
    max_area_px: 50000.0
    border_margin_px: 1
    # One blob: 2*pi*(mu20 + mu02)/m00^2 <= max_compactness (disc 1.0, square 1.05); otherwise (or area
    # too large) the largest 8-connected component in the limits when clutter_fallback, else lost.
    max_compactness: 4.0
    clutter_fallback: true
    roi_half_size_px: 64          # tracking window around the last centroid (0: whole frame every time)
    # Intrinsics while no valid /camera/camera_info arrives; principal_point unset = image centre.
    use_camera_info: true
    focal_px: 800.0
    mono16_shift: 8
    publish_debug_image: false
    diagnostics_period_s: 1.0
