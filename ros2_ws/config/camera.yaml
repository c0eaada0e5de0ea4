# pantilt_hw `camera` node: a real camera through OpenCV VideoCapture (docs/simulator.md). Run:
#   python -m pantilt_hw.camera_node --ros-args --params-file ros2_ws/config/camera.yaml
camera:
  ros__parameters:
    source: "0"                   # device index (digits) or a video file path (read-only)
    encoding: mono8               # mono8 (converted) or bgr8 (as captured)
    frame_rate_hz: 10.0           # capture/publish rate; files are played at it
    width: 0                      # 0 = native; devices are asked for it, files are resized
    height: 0
    loop: false                   # files: start again at the end
    # camera_calibration YAML; empty = an ideal pinhole of focal_px at the image centre. Example (the
    # sim's camera): share/pantilt_hw/config/calibration_sim_640x480.yaml
    calibration_file: ""
    focal_px: 800.0
    frame_id: camera_optical_frame
    reopen_period_s: 1.0          # a stopped stream is retried this often
    diagnostics_period_s: 1.0
