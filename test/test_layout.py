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


def package_imports() -> dict:
    """Map each module of the package to the package modules it imports (anywhere in it)."""
    import ast
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / 'curved_deposition'
    modules = {'.'.join(('curved_deposition',) + p.relative_to(root).with_suffix('').parts):
               p for p in root.rglob('*.py')}
    modules = {name.removesuffix('.__init__'): path for name, path in modules.items()}
    graph = {}
    for name, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            found |= {n for n in names if n in modules and n != name}
        graph[name] = found
    return graph


def test_the_package_has_no_import_circle():
    import networkx
    cycles = list(networkx.simple_cycles(networkx.DiGraph(
        [(a, b) for a, targets in package_imports().items() for b in targets])))
    assert cycles == [], f'import circles: {cycles}'


def test_imports_point_down_the_rooms():
    """The import graph points down: geometry imports no other room, robot no output writer."""
    below = {'geometry': ('robot', 'outputs', 'ros'), 'robot': ('outputs', 'ros'),
             'outputs': ('ros',)}
    wrong = [(a, b) for a, targets in package_imports().items() for b in targets
             for room, forbidden in below.items()
             if a.startswith(f'curved_deposition.{room}.')
             and any(b.startswith(f'curved_deposition.{f}') for f in forbidden)]
    assert wrong == []
