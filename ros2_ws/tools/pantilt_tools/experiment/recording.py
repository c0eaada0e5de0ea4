"""A rosbag2 (MCAP) of an in-process run, with the topics and message types the graph would publish.

``pantilt experiment --bag DIR`` in-process writes what the nodes would have published: the simulator's
ground truth, the tracker's target angles and found flag, the controller's torque commands and its
estimates, each stamped with its sim time. A ``--graph`` run records the real topics instead
(:class:`pantilt_tools.bags.BagRecorder` in the graph runner).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

#: Joint names of /sim/ground_truth (docs/architecture.md): camera angle, joint angle, base angle per axis.
GROUND_TRUTH_NAMES = ('pan_camera', 'pan_joint', 'pan_base', 'tilt_camera', 'tilt_joint', 'tilt_base')


class BagExistsError(FileExistsError):
    """The bag directory exists already (a recording never overwrites)."""


def _stamp(msg_stamp: Any, t: float) -> int:
    t_ns = round(t * 1e9)
    msg_stamp.sec = t_ns // 1_000_000_000
    msg_stamp.nanosec = t_ns % 1_000_000_000
    return t_ns


def run_messages(result: Any) -> Iterator[tuple[str, str, int, Any]]:
    """The messages of an in-process run, in time order per topic: (topic, type, t_ns, message)."""
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool, Float64MultiArray

    record = result.record
    joint = record.joint_angle
    for i, t in enumerate(record.t):
        msg = JointState()
        t_ns = _stamp(msg.header.stamp, float(t))
        camera = record.true_error[i]
        q = joint[i] if joint is not None else (np.nan, np.nan)
        msg.name = list(GROUND_TRUTH_NAMES)
        msg.position = [
            float(camera[0]),
            float(q[0]),
            float(camera[0] - q[0]),
            float(camera[1]),
            float(q[1]),
            float(camera[1] - q[1]),
        ]
        yield '/sim/ground_truth', 'sensor_msgs/msg/JointState', t_ns, msg
    image_sign = np.asarray(result.scenario.camera.image_sign, dtype=float)
    for j, t in enumerate(record.frame_t):
        found = Bool()
        found.data = bool(record.found[j])
        t_ns = round(float(t) * 1e9)
        yield '/vision/target_found', 'std_msgs/msg/Bool', t_ns, found
        angles = Vector3Stamped()
        _stamp(angles.header.stamp, float(t))
        angles.header.frame_id = 'camera_optical'
        image = record.measured[j] * image_sign  # back from x̃ to the tracker's image angles
        angles.vector.x, angles.vector.y = float(image[0]), float(image[1])
        yield '/vision/target_angles', 'geometry_msgs/msg/Vector3Stamped', t_ns, angles
    for name, values in record.estimates.items():
        if name not in ('m_hat', 'd_hat', 's', 'u'):
            continue
        for j, t in enumerate(record.estimate_t):
            if not np.all(np.isfinite(values[j])):
                continue
            msg = Float64MultiArray()
            msg.data = [float(v) for v in values[j]]
            yield f'/control/{name}', 'std_msgs/msg/Float64MultiArray', round(float(t) * 1e9), msg


def write_run_bag(result: Any, out_dir: str | Path) -> Path:
    """Write the bag of an in-process run into ``out_dir`` (which must not exist).

    Raises:
        BagExistsError: ``out_dir`` exists.
    """
    from pantilt_tools.bags import write_bag

    out_dir = Path(out_dir)
    if out_dir.exists():
        raise BagExistsError(f'{out_dir} exists: refusing to overwrite')
    messages = sorted(run_messages(result), key=lambda m: m[2])
    write_bag(out_dir, messages)
    return out_dir
