"""Pan/tilt hardware interface: torque and RVDT driver node, its simulator backend, a camera node."""
