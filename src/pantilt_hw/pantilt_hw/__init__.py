"""Pan/tilt hardware interface: motor torque and RVDT driver node with a simulator backend (plant of eq. 1, camera rendering), and a real camera node."""
