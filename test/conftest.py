# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Fixtures for the ROS tests: an isolated ROS environment, node processes, an rclpy client.

Every ROS test gets its own ROS_DOMAIN_ID (reserved across processes by domain_coordinator),
discovery kept on localhost and logs under the test's tmp folder, both for the node processes it
starts and for the rclpy client in the test process. Started processes are always stopped.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

ROS_ENV_KEYS = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOG_DIR')


@pytest.fixture
def ros_env(tmp_path, monkeypatch) -> dict:
    """Return the environment of an isolated ROS graph; also applied to this process."""
    from domain_coordinator import domain_id
    with domain_id() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_LOG_DIR=str(tmp_path / 'ros_log'), PYTHONUNBUFFERED='1')
        for key in ROS_ENV_KEYS:
            monkeypatch.setenv(key, env[key])
        yield env


class NodeProcess:
    """One ROS node running as a subprocess, output captured to a log file."""

    def __init__(self, name: str, args: list, env: dict, log_dir: Path):
        self.name = name
        self.log_path = log_dir / f'{name}.log'
        self._log = open(self.log_path, 'w', encoding='utf-8')
        self.process = subprocess.Popen([sys.executable, *args], env=env, stdout=self._log,
                                        stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def output(self) -> str:
        """Return what the process printed so far."""
        self._log.flush()
        return self.log_path.read_text(encoding='utf-8', errors='replace')

    def tail(self, lines: int = 40) -> str:
        """Return the last lines of the output, for assertion messages."""
        return f'--- {self.name} output ---\n' + '\n'.join(self.output().splitlines()[-lines:])

    def alive(self) -> bool:
        """Tell whether the process is still running."""
        return self.process.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """Stop with SIGINT (as Ctrl-C would), kill if it does not exit in time."""
        if self.alive():
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout)
        self._log.close()
        return self.process.returncode


@pytest.fixture
def start_node(ros_env, tmp_path):
    """Return a function starting ``python -m module --ros-args ...``; stops them all after."""
    started = []

    def start(module: str, *ros_args: str, name: str = '') -> NodeProcess:
        args = ['-m', module, '--ros-args', *ros_args]
        node = NodeProcess(name or module.rsplit('.', 1)[-1], args, ros_env, tmp_path)
        started.append(node)
        return node

    yield start
    for node in reversed(started):
        node.stop()


@pytest.fixture
def ros_client(ros_env):
    """Return an rclpy node in its own context on this test's domain, spun by the caller."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('test_client', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield Client(node, executor)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


class Client:
    """The test's rclpy node with waiting helpers."""

    def __init__(self, node, executor):
        self.node = node
        self.executor = executor

    def wait_for(self, future, timeout: float, what: str, *nodes: NodeProcess):
        """Spin until the future is done; fail with the node outputs on time-out."""
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        if not future.done():
            pytest.fail(f'no {what} within {timeout} s\n' + '\n'.join(n.tail() for n in nodes))
        return future.result()

    def spin_until(self, condition, timeout: float, what: str, *nodes: NodeProcess) -> None:
        """Spin until condition() is true; fail with the node outputs on time-out."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                pytest.fail(f'no {what} within {timeout} s\n' +
                            '\n'.join(n.tail() for n in nodes))
            for node in nodes:
                if not node.alive():
                    pytest.fail(f'{node.name} exited while waiting for {what}\n{node.tail()}')
            self.executor.spin_once(timeout_sec=0.05)
