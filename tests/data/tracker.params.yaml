# Parameters of the tracker node in the golden run (tests/data/regenerate.py)
/tracker:
  ros__parameters:
    border_margin_px: 1
    clutter_fallback: true
    diagnostics_period_s: 1.0
    focal_px: 800.0
    max_area_px: 50000.0
    max_compactness: 4.0
    min_area_px: 20.0
    min_contrast: 20.0
    mode: weighted
    mono16_shift: 8
    negate: true
    otsu_subsample: 4
    publish_debug_image: false
    roi_half_size_px: 64
    start_type_description_service: true
    threshold_level: 128
    threshold_mode: fixed
    use_camera_info: true
    use_sim_time: true
