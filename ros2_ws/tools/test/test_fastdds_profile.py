"""The project's Fast DDS profile: what it sets, and that Fast DDS takes it (a real participant)."""

import os
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest

from pantilt_tools.launch import default_profile_path, free_domain_id, launch_environment

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
#: The Bus Watchdog of ros2_ws/config/hil/hardware.yaml, s: a process held longer trips the servos.
BUS_WATCHDOG_S = 0.5


def shm_transport() -> ElementTree.Element:
    root = ElementTree.parse(default_profile_path()).getroot()
    found = [t for t in root.iterfind('.//f:transport_descriptor', NS)
             if t.findtext('f:type', None, NS) == 'SHM']
    assert len(found) == 1
    return found[0]


def test_the_shared_memory_transport_keeps_images_and_checks_ports_quickly():
    shm = shm_transport()
    assert int(shm.findtext('f:segment_size', None, NS)) == 16 * 1024 * 1024
    # Fast DDS sleeps a third of it between a port's health checks, its send mutex held (latency.md § 18)
    healthy_check_s = int(shm.findtext('f:healthy_check_timeout_ms', None, NS)) * 1e-3
    assert healthy_check_s / 3 < BUS_WATCHDOG_S / 5
    assert healthy_check_s >= 0.1            # a listener starved briefly is not declared dead


def test_fast_dds_takes_the_profile():
    """A participant started on the profile logs no XML error and maps a 16 MiB segment."""
    pytest.importorskip('rclpy')
    code = ('import os, rclpy, time\n'
            'rclpy.init()\n'
            'node = rclpy.create_node("profile_probe")\n'
            'pub = node.create_publisher(__import__("std_msgs.msg").msg.String, "/profile_probe", 1)\n'
            'maps = open(f"/proc/{os.getpid()}/maps").read().splitlines()\n'
            'sizes = {}\n'
            'for line in maps:\n'
            '    if "/dev/shm/fastrtps_" in line and "port" not in line:\n'
            '        lo, hi = (int(x, 16) for x in line.split()[0].split("-"))\n'
            '        name = line.rsplit("/", 1)[1]\n'
            '        sizes[name] = sizes.get(name, 0) + hi - lo\n'
            'print("segments", max(sizes.values(), default=0))\n'
            'node.destroy_node()\n'
            'rclpy.shutdown()\n')
    env = launch_environment(dict(os.environ), domain_id=free_domain_id())
    assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']) == default_profile_path()
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'XMLPARSER' not in result.stdout + result.stderr, result.stdout + result.stderr
    largest = int(result.stdout.split('segments', 1)[1].split()[0])
    assert largest >= 16 * 1024 * 1024, result.stdout
