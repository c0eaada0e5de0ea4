"""Stewart-platform base disturbance generator: waveforms, 6-6 inverse kinematics and the disturbance node."""
