# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The "Jazzy workspace" commands of docs/ros.md, run in a temporary workspace with the venv's ROS.

The repository (its tracked and new files, as a stand-in remote) is cloned into ``ws/src``;
rosdep resolves every key of both package.xml files for Jazzy on Ubuntu 24.04 against the
rosdistro copy in test/data (it cannot install apt packages here, so it runs with
``--simulate``); colcon builds both packages with the venv as the ROS underlay; the built
install starts the planner, and ``launch/deposition.launch.py`` runs through
``launch.LaunchService``.
"""

import gzip
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import time

from conftest import NodeProcess
import pytest
import trimesh

from curved_deposition.ros.client import call_service
from curved_deposition_interfaces.srv import PlanDeposition

ROOT = Path(__file__).resolve().parents[1]
PREFIX = Path(sys.prefix)
ROSDISTRO = ROOT / 'test' / 'data' / 'rosdistro'
WORKSPACE_DOC, WORKSPACE_SECTION = ROOT / 'docs' / 'ros.md', '## In a Jazzy workspace'


def readme_block(number: int) -> str:
    """Return the text of the number-th bash block of the docs' Jazzy workspace section."""
    text = WORKSPACE_DOC.read_text(encoding='utf-8')
    return text.split(WORKSPACE_SECTION, 1)[1].split('```bash')[number + 1].split('```', 1)[0]


def readme_commands() -> list:
    """Return the commands of the docs' Jazzy workspace block, one string each."""
    return [line.split('  #', 1)[0].strip() for line in readme_block(0).splitlines()
            if line.strip() and not line.lstrip().startswith('#')]


def tracked_files() -> list:
    """Return the repository's files as a clone would have them (tracked and new, not ignored)."""
    listed = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard', '-z'], cwd=ROOT,
                            capture_output=True, check=True, timeout=30).stdout.decode()
    return [name for name in listed.split('\0') if name and (ROOT / name).is_file()]


def rosdep_env(tmp: Path) -> dict:
    """Return the variables pointing rosdep at the test/data rosdistro copy (unpacked in tmp)."""
    data = tmp / 'rosdistro'
    for packed in ROSDISTRO.rglob('*.gz'):
        target = data / packed.relative_to(ROSDISTRO).with_suffix('')
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(gzip.decompress(packed.read_bytes()))
    sources = tmp / 'sources.list.d'
    sources.mkdir()
    (sources / '20-default.list').write_text(
        f'yaml file://{data}/rosdep/base.yaml\nyaml file://{data}/rosdep/python.yaml\n')
    return {'ROSDEP_SOURCE_PATH': str(sources), 'ROS_HOME': str(tmp / 'ros_home'),
            'ROSDISTRO_INDEX_URL': f'file://{data}/index-v4.yaml'}


def ros_build_env(tmp: Path) -> dict:
    """Environment with the venv as the ROS underlay: what sourcing /opt/ros/jazzy gives."""
    return dict(os.environ, PATH=f'{PREFIX / "bin"}{os.pathsep}{os.environ.get("PATH", "")}',
                AMENT_PREFIX_PATH=str(PREFIX), CMAKE_PREFIX_PATH=str(PREFIX),
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_LOG_DIR=str(tmp / 'ros_log'),
                COLCON_HOME=str(tmp / 'colcon_home'))


def run(command: str, cwd: Path, env: dict, timeout: float) -> str:
    """Run one shell command; return its output, fail the test with it on error."""
    result = subprocess.run(['bash', '-c', command], cwd=cwd, env=env, capture_output=True,
                            text=True, timeout=timeout)
    output = result.stdout + result.stderr
    assert result.returncode == 0, f'{command}\nfailed:\n{output[-6000:]}'
    return output


def as_run_here(command: str, ws: Path) -> str:
    """Adapt one workspace command to this machine: the local repository, rosdep offline."""
    command = command.replace('~/ws', str(ws)).replace('<repo>', str(ws.parent / 'remote'))
    if command.split()[:2] == ['rosdep', 'install']:
        # No apt here, no network: print what would be installed for Jazzy on noble.
        command += ' --simulate --os=ubuntu:noble --rosdistro jazzy'
    if command.split()[:2] == ['colcon', 'build']:
        command += (' --event-handlers console_direct- --cmake-args -DBUILD_TESTING=OFF'
                    f' -DPython3_EXECUTABLE={sys.executable}')
    return command


@pytest.fixture(scope='module')
def workspace(tmp_path_factory) -> dict:
    """Run the Jazzy workspace commands of docs/ros.md in a new workspace; return the outputs."""
    tmp = tmp_path_factory.mktemp('jazzy')
    ws = tmp / 'ws'
    ws.mkdir()
    repo = tmp / 'remote'           # stands for the remote: the files a clone would get
    for name in tracked_files():
        (repo / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, repo / name)
    run('git init -q && git add -A && git -c user.name=t -c user.email=t@t commit -qm t', repo,
        dict(os.environ), 60)
    env = dict(ros_build_env(tmp), **rosdep_env(tmp))
    run('rosdep update --rosdistro jazzy', ws, env, 120)
    outputs = [run(as_run_here(command, ws), ws, env, 600) for command in readme_commands()]
    return {'ws': ws, 'env': env, 'outputs': outputs, 'install': ws / 'install'}


def test_readme_has_three_workspace_commands():
    commands = readme_commands()
    assert [c.split('&&')[-1].split()[:2] for c in commands] == [
        ['git', 'clone'], ['rosdep', 'install'], ['colcon', 'build']], commands


def test_the_pip_step_installs_what_rosdep_cannot_at_the_pinned_versions():
    pins = dict(re.findall(r'([A-Za-z0-9_.-]+)==([0-9][^\s\\]*)', readme_block(1)))
    requirements = dict(re.findall(r'^([A-Za-z0-9_.-]+)==(\S+)$',
                                   (ROOT / 'requirements.txt').read_text(), re.MULTILINE))
    assert pins and {name: requirements.get(name) for name in pins} == pins
    manifest = (ROOT / 'package.xml').read_text(encoding='utf-8')
    pip_only = re.search(r'<!-- No rosdep rule.*?-->', manifest, re.DOTALL).group(0)
    assert all(name in pip_only for name in pins), (pins, pip_only)
    assert "'numpy<2'" in readme_block(1) and 'pin==' not in readme_block(1)


def test_rosdep_resolves_every_key_of_both_packages_for_jazzy_on_noble(workspace):
    assert 'All required rosdeps installed' in workspace['outputs'][1] or \
        'apt-get install' in workspace['outputs'][1], workspace['outputs'][1]
    # Without the venv as underlay nothing counts as installed: every key must resolve.
    command = as_run_here(readme_commands()[1], workspace['ws'])
    env = {k: v for k, v in workspace['env'].items() if k != 'AMENT_PREFIX_PATH'}
    resolved = run(command, workspace['ws'], env, 300)
    assert 'Cannot locate rosdep definition' not in resolved, resolved
    installs = set(re.findall(r'apt-get install -y (\S+)', resolved))
    # ROS packages come from the Jazzy release, Python ones from noble's apt (no pip keys).
    assert {'ros-jazzy-rclpy', 'ros-jazzy-pinocchio', 'ros-jazzy-launch-ros',
            'ros-jazzy-rosidl-default-generators', 'python3-scipy'} <= installs, resolved
    assert '[pip]' not in resolved, resolved


def test_colcon_lists_both_packages_from_the_workspace_root(workspace):
    command = next(c for c in readme_commands() if c.startswith('colcon build'))
    listed = run(command.replace('colcon build', 'colcon list --names-only'), workspace['ws'],
                 workspace['env'], 60).split()
    assert sorted(listed) == ['curved_deposition', 'curved_deposition_interfaces']
    # Without the documented paths colcon stops at the root package (docs/limits.md).
    plain = run('colcon list --names-only', workspace['ws'], workspace['env'], 60).split()
    assert plain == ['curved_deposition']


def installed_env(workspace: dict, ros_env: dict) -> dict:
    """Environment of a sourced install/setup.bash: the built packages over the venv's ROS."""
    install = workspace['install']
    sites = [str(next((install / package / 'lib').glob('python3*/site-packages')))
             for package in ('curved_deposition', 'curved_deposition_interfaces')]
    prefixes = [str(install / 'curved_deposition'), str(install / 'curved_deposition_interfaces'),
                str(PREFIX)]
    # Installed outside the venv prefix, the typesupport libraries need LD_LIBRARY_PATH.
    return dict(ros_env, PYTHONPATH=os.pathsep.join(sites),
                AMENT_PREFIX_PATH=os.pathsep.join(prefixes),
                PATH=f'{PREFIX / "bin"}{os.pathsep}{os.environ.get("PATH", "")}',
                LD_LIBRARY_PATH=os.pathsep.join([
                    str(install / 'curved_deposition_interfaces' / 'lib'),
                    os.environ.get('LD_LIBRARY_PATH', '')]))


def test_the_installed_packages_import_and_the_planner_starts(workspace, ros_env, tmp_path):
    install = workspace['install']
    lib = install / 'curved_deposition' / 'lib' / 'curved_deposition'
    assert (lib / 'planner').is_file() and (lib / 'executor').is_file()
    share = install / 'curved_deposition' / 'share' / 'curved_deposition'
    assert (share / 'config' / 'planner.yaml').is_file()
    assert (share / 'launch' / 'deposition.launch.py').is_file()
    assert (install / 'curved_deposition_interfaces' / 'share' / 'curved_deposition_interfaces' /
            'srv' / 'PlanDeposition.srv').is_file()
    env = installed_env(workspace, ros_env)
    check = ('import curved_deposition, curved_deposition_interfaces\n'
             'from curved_deposition_interfaces.action import PlanDeposition as A\n'
             'from curved_deposition_interfaces.srv import PlanDeposition as S\n'
             'from rclpy.type_support import check_for_type_support\n'
             'check_for_type_support(A)\ncheck_for_type_support(S)\n'
             'print(curved_deposition.__file__)\nprint(curved_deposition_interfaces.__file__)\n')
    result = subprocess.run([sys.executable, '-c', check], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert all(path.startswith(str(install)) for path in result.stdout.split()), result.stdout
    # The installed executable (what `ros2 run curved_deposition planner` starts) comes up.
    planner = NodeProcess('installed_planner', [str(lib / 'planner')], env, tmp_path)
    try:
        wait_for_output(planner, 'planner ready', 60)
    finally:
        planner.stop()


def wait_for_output(process: NodeProcess, text: str, timeout: float) -> None:
    """Wait until text appears in the output of a running process; fail with its tail."""
    deadline = time.monotonic() + timeout
    while text not in process.output():
        assert process.alive() and time.monotonic() < deadline, process.tail()
        time.sleep(0.2)


LAUNCH = """
import sys
import launch
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
service = launch.LaunchService(noninteractive=True)
service.include_launch_description(launch.LaunchDescription([IncludeLaunchDescription(
    PythonLaunchDescriptionSource(sys.argv[1]),
    launch_arguments=[argument.split(':=', 1) for argument in sys.argv[2:]])]))
sys.exit(service.run())
"""


@pytest.fixture
def launch(workspace, ros_env, tmp_path):
    """Return a function running the installed deposition.launch.py through LaunchService.

    Each runs in a subprocess with the built install over the venv; after the test the launch
    and any node left behind (found by the test's ROS_LOG_DIR) are stopped.
    """
    pytest.importorskip('launch_ros', reason='launch/launch_ros not installed: make setup '
                        'installs them from ../shared/vendor/ros2-launch-jazzy')
    launch_file = (workspace['install'] / 'curved_deposition' / 'share' / 'curved_deposition' /
                   'launch' / 'deposition.launch.py')
    env = installed_env(workspace, ros_env)
    started = []

    def start(*arguments: str) -> NodeProcess:
        started.append(NodeProcess('launch', ['-c', LAUNCH, str(launch_file), *arguments], env,
                                   tmp_path))
        return started[-1]

    yield start
    for process in started:
        process.stop()
    stop_leftovers(env['ROS_LOG_DIR'])


def stop_leftovers(log_dir: str) -> list:
    """Kill the processes still running with this ROS_LOG_DIR (launched nodes); return pids."""
    marker = f'ROS_LOG_DIR={log_dir}'.encode()
    pids = []
    for proc in Path('/proc').iterdir():
        if proc.name.isdigit() and int(proc.name) != os.getpid():
            try:
                if marker in (proc / 'environ').read_bytes().split(b'\0'):
                    pids.append(int(proc.name))
            except OSError:
                continue
    for pid in pids:
        os.kill(pid, signal.SIGKILL)
    return pids


def test_launch_file_runs_serves_a_plan_and_shuts_down(launch, ros_env, ros_client, tmp_path):
    parts = tmp_path / 'parts'
    parts.mkdir()
    trimesh.creation.box((4.0, 4.0, 2.0)).export(parts / 'box.stl')
    params = tmp_path / 'params.yaml'
    params.write_text(f'planner:\n  ros__parameters:\n    allowed_directories: ["{parts}"]\n'
                      f'    output_directory: "{tmp_path / "out"}"\n')
    launched = launch('robot:=ur5', 'use_robot_state_publisher:=false', f'params_file:={params}')
    try:
        wait_for_output(launched, 'planner ready', 60)
        wait_for_output(launched, 'executor ready: ur5', 60)
        client = ros_client.node.create_client(PlanDeposition, 'plan_deposition')
        assert client.wait_for_service(timeout_sec=30.0), launched.tail()
        settled = time.monotonic() + 1.0
        ros_client.spin_until(lambda: time.monotonic() > settled, 10, 'discovery', launched)
        reply = call_service(ros_client.executor, client, PlanDeposition.Request(
            part_path=str(parts / 'box.stl'), layer_height_m=0.001, spacing_m=0.001), 120)
        assert reply.success, reply.message
        assert all(Path(name).is_file() for name in reply.output_files), reply.output_files
        launched.process.send_signal(signal.SIGINT)
        assert launched.process.wait(30) == 0, launched.tail()
    finally:
        launched.stop()
    assert stop_leftovers(ros_env['ROS_LOG_DIR']) == [], launched.tail()


def test_a_launch_that_cannot_start_robot_state_publisher_starts_nothing(launch, ros_env):
    launched = launch('robot:=ur5')
    returncode = launched.process.wait(60)
    launched.stop()
    output = launched.log_path.read_text(encoding='utf-8')
    assert returncode == 1 and "package 'robot_state_publisher' not found" in output, output
    assert 'process started' not in output, output
    assert stop_leftovers(ros_env['ROS_LOG_DIR']) == [], output


def test_a_launch_whose_node_fails_stops_the_other_one(launch, ros_env):
    launched = launch('robot:=no_such_robot', 'use_robot_state_publisher:=false')
    launched.process.wait(60)       # the executor cannot load the robot and exits
    launched.stop()
    output = launched.log_path.read_text(encoding='utf-8')
    assert re.search(r'executor-\d+\]: process has died', output), output
    assert 'executor exited: stopping the launch' in output, output
    assert stop_leftovers(ros_env['ROS_LOG_DIR']) == [], output
