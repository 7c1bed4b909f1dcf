# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The core loads no ROS: every module of geometry, robot and outputs imports without rclpy."""

import subprocess
import sys
import textwrap

CHECK = textwrap.dedent("""
    import importlib, pkgutil, sys
    import curved_deposition
    for room in ('geometry', 'robot', 'outputs'):
        package = importlib.import_module('curved_deposition.' + room)
        for module in pkgutil.iter_modules(package.__path__):
            importlib.import_module(f'curved_deposition.{room}.{module.name}')
    importlib.import_module('curved_deposition.pipeline')
    importlib.import_module('curved_deposition.cli')
    ros = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'builtin_interfaces')
                 or m.split('.')[0].endswith('_msgs') or m.startswith('curved_deposition.ros'))
    print('\\n'.join(ros))
    sys.exit(1 if ros else 0)
""")


def test_core_rooms_import_no_ros_in_a_fresh_interpreter():
    result = subprocess.run([sys.executable, '-c', CHECK], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, f'ROS loaded by the core:\n{result.stdout}{result.stderr}'


def test_the_ros_room_does_load_ros_messages():
    check = ('import sys, curved_deposition.ros.conversions\n'
             "sys.exit(0 if 'nav_msgs.msg' in sys.modules else 1)")
    assert subprocess.run([sys.executable, '-c', check], timeout=120).returncode == 0
