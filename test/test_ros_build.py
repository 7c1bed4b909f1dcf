# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Both packages build with colcon against the ROS 2 Jazzy installed in the venv.

The source tree is copied first so the build leaves nothing in the repository. colcon does not
descend into a folder that is itself a package, so the nested interfaces/ package is found only
through ``--base-paths . interfaces``.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys
import time

from conftest import NodeProcess
import pytest

ROOT = Path(__file__).resolve().parents[1]
PREFIX = Path(sys.prefix)
SKIP = ('.git', '.venv', 'build', 'install', 'log', 'out', '__pycache__', '*.egg-info',
        '.pytest_cache')


def colcon_env(tmp_path: Path) -> dict:
    """Environment for colcon: the venv as ROS prefix, no network discovery, logs in tmp."""
    return dict(os.environ, PATH=f'{PREFIX / "bin"}{os.pathsep}{os.environ.get("PATH", "")}',
                AMENT_PREFIX_PATH=str(PREFIX), CMAKE_PREFIX_PATH=str(PREFIX),
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_LOG_DIR=str(tmp_path / 'ros_log'),
                COLCON_HOME=str(tmp_path / 'colcon_home'))


def colcon(args: list, cwd: Path, env: dict, timeout: float) -> str:
    """Run colcon and return its output; fail the test with the output on error."""
    result = subprocess.run([str(PREFIX / 'bin' / 'colcon'), '--log-base', str(cwd / 'log'),
                             *args], cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=timeout)
    output = result.stdout + result.stderr
    assert result.returncode == 0, f'colcon {" ".join(args)} failed:\n{output[-6000:]}'
    return output


@pytest.fixture(scope='module')
def workspace(tmp_path_factory) -> Path:
    """Copy the source tree into a workspace whose root is the ament_python package."""
    source = tmp_path_factory.mktemp('ws') / 'curved_deposition'
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(*SKIP))
    return source


def test_colcon_finds_the_nested_package_only_with_base_paths(workspace, tmp_path):
    env = colcon_env(tmp_path)
    plain = colcon(['list', '--names-only'], workspace, env, 60).split()
    both = colcon(['list', '--names-only', '--base-paths', '.', 'interfaces'], workspace, env,
                  60).split()
    assert plain == ['curved_deposition']
    assert sorted(both) == ['curved_deposition', 'curved_deposition_interfaces']


def test_colcon_builds_both_packages(workspace, tmp_path, ros_env):
    env = colcon_env(tmp_path)
    colcon(['build', '--base-paths', '.', 'interfaces', '--event-handlers', 'console_direct-',
            '--cmake-args', '-DBUILD_TESTING=OFF', f'-DPython3_EXECUTABLE={sys.executable}'],
           workspace, env, 420)
    install = workspace / 'install'
    lib = install / 'curved_deposition' / 'lib' / 'curved_deposition'
    assert (lib / 'planner').is_file() and (lib / 'executor').is_file()
    share = install / 'curved_deposition' / 'share' / 'curved_deposition'
    assert (share / 'config' / 'planner.yaml').is_file()
    assert (share / 'launch' / 'deposition.launch.py').is_file()
    interfaces = install / 'curved_deposition_interfaces'
    assert (interfaces / 'share' / 'curved_deposition_interfaces' / 'srv' /
            'PlanDeposition.srv').is_file()
    sites = [next((install / package / 'lib').glob('python3*/site-packages'))
             for package in ('curved_deposition', 'curved_deposition_interfaces')]
    check = ('import curved_deposition, curved_deposition_interfaces\n'
             'from curved_deposition_interfaces.action import PlanDeposition as A\n'
             'from curved_deposition_interfaces.srv import PlanDeposition as S\n'
             'from rclpy.type_support import check_for_type_support\n'
             'check_for_type_support(A)\ncheck_for_type_support(S)\n'
             'print(curved_deposition.__file__)\nprint(curved_deposition_interfaces.__file__)\n')
    # Installed outside the venv prefix, the typesupport libraries need LD_LIBRARY_PATH.
    run_env = dict(ros_env, PYTHONPATH=os.pathsep.join(map(str, sites)),
                   AMENT_PREFIX_PATH=os.pathsep.join(
                       [str(install / 'curved_deposition'), str(interfaces), str(PREFIX)]),
                   LD_LIBRARY_PATH=f'{interfaces / "lib"}{os.pathsep}'
                                   f'{os.environ.get("LD_LIBRARY_PATH", "")}')
    result = subprocess.run([sys.executable, '-c', check], cwd=tmp_path, env=run_env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == [str(site / name / '__init__.py') for site, name in
                                     zip(sites, ('curved_deposition',
                                                 'curved_deposition_interfaces'))]

    # The installed executable (what `ros2 run curved_deposition planner` starts) comes up.
    planner = NodeProcess('installed_planner', [str(lib / 'planner')], run_env, tmp_path)
    try:
        deadline = time.monotonic() + 60
        while 'planner ready' not in planner.output() and time.monotonic() < deadline:
            assert planner.alive(), planner.tail()
            time.sleep(0.2)
        assert 'planner ready' in planner.output(), planner.tail()
    finally:
        planner.stop()
