"""The project's ``ros2`` command: ros2cli's run/topic/node/param/service/bag verbs over rclpy.

Installed into the venv by scripts/setup.sh only where no real ros2cli is importable.
"""
