# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""End-to-end ROS demo (``make demo``): planner and executor nodes, one service call.

Starts the planner and the loopback executor as separate processes (discovery on localhost,
logs under the output folder), calls ``plan_deposition`` with a part, waits for the executor
to finish the trajectory, prints the summary, the tracking error and where the files are, and
stops both processes whatever happens.
"""

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import List, Optional

from domain_coordinator import domain_id
import rclpy
from rclpy.executors import SingleThreadedExecutor

from curved_deposition.geometry.frames import mm_to_m
from curved_deposition.ros.client import call_service, CallFailed
from curved_deposition.ros.node_support import LATCHED
from curved_deposition_interfaces.msg import ExecutionStatus
from curved_deposition_interfaces.srv import PlanDeposition

NODE_STOP_TIMEOUT_S = 10.0


def ros_environment(log_dir: Path, domain: int) -> dict:
    """Set the ROS network rule in os.environ (for this process and the nodes) and return it."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_LOG_DIR'] = str(log_dir)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['PYTHONUNBUFFERED'] = '1'
    return dict(os.environ)


def start_node(module: str, params: List[str], log: Path, env: dict) -> subprocess.Popen:
    """Start ``python -m module --ros-args -p ...`` with its output in a log file."""
    args = [sys.executable, '-m', module, '--ros-args']
    for param in params:
        args += ['-p', param]
    with open(log, 'w', encoding='utf-8') as stream:
        return subprocess.Popen(args, env=env, stdout=stream, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)


def stop_node(process: subprocess.Popen) -> None:
    """Stop a node with SIGINT; kill it if it does not exit in time."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(NODE_STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(NODE_STOP_TIMEOUT_S)


def call_and_watch(args: argparse.Namespace, part: Path) -> int:
    """Call the planner service, then wait for the executor's DONE status; print the results."""
    rclpy.init()
    node = rclpy.create_node('deposition_demo')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        done = []

        def on_status(msg: ExecutionStatus) -> None:
            if msg.state == ExecutionStatus.DONE:
                done.append(msg)
        node.create_subscription(ExecutionStatus, '/deposition_execution', on_status, LATCHED)
        client = node.create_client(PlanDeposition, 'plan_deposition')
        if not client.wait_for_service(timeout_sec=60.0):
            print('demo: the planner service did not appear within 60 s', file=sys.stderr)
            return 1
        request = PlanDeposition.Request(part_path=str(part), robot=args.robot,
                                         layer_height_m=float(mm_to_m(args.layer_height)),
                                         spacing_m=float(mm_to_m(args.spacing)))
        print(f'demo: planning {part} for {args.robot or "the default robot"} ...', flush=True)
        start = time.monotonic()
        try:
            response = call_service(executor, client, request, args.timeout)
        except CallFailed as exc:
            print(f'demo: {exc}', file=sys.stderr)
            return 1
        if not response.success:
            print(f'demo: planning failed: {response.message}', file=sys.stderr)
            return 1
        print(f'demo: {response.message} ({time.monotonic() - start:.1f} s)')
        print(json.dumps(summary_view(response.summary), indent=2))
        deadline = time.monotonic() + args.timeout
        while not done and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        if not done:
            print('demo: the executor did not finish in time', file=sys.stderr)
            return 1
        print(f'demo: executor {done[0].message}')
        tolerance_mm = json.loads(response.summary.summary_json)['robot']['path_tolerance_mm']
        verdict = 'within' if done[0].max_tracking_error_m * 1e3 <= tolerance_mm else 'OVER'
        print(f'demo: tracking error {verdict} the planner tolerance of {tolerance_mm} mm')
        print(f'demo: plan files in {response.summary.output_directory}')
        return 0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def summary_view(summary) -> dict:
    """Return the figures worth printing from a DepositionSummary."""
    full = json.loads(summary.summary_json)
    keys = ('faces', 'layers', 'curved_layers', 'flat_layers', 'volume_ratio', 'max_tilt_deg',
            'stage_seconds')
    robot_keys = ('name', 'duration_s', 'path_duration_s', 'samples',
                  'ik_max_position_error_mm', 'ik_max_axis_error_deg', 'max_path_deviation_mm',
                  'path_tolerance_mm', 'limits_ok')
    view = {k: full[k] for k in keys if k in full}
    robot = full.get('robot', {})
    view['robot'] = {k: robot[k] for k in robot_keys if k in robot}
    view['robot'].update({f'{move}_s': robot[move]['duration_s']
                          for move in ('approach', 'retreat') if move in robot})
    view.update(path_points=summary.path_points, path_length_m=round(summary.path_length_m, 4),
                travel_moves=summary.travel_moves, trajectory_points=summary.trajectory_points,
                duration_s=round(summary.duration_s, 2),
                planning_time_s=round(summary.planning_time_s, 2))
    return view


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of the demo."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('part', type=Path, help='part file (STL, OBJ, PLY or 3MF; mm)')
    parser.add_argument('--out', type=Path, default=Path('out/demo'), help='output folder')
    parser.add_argument('--robot', default='', help='robot name; default: the planner parameter')
    parser.add_argument('--layer-height', type=float, default=0.0, help='mm; 0 = planner.yaml')
    parser.add_argument('--spacing', type=float, default=0.0, help='mm; 0 = planner.yaml')
    parser.add_argument('--max-run', type=float, default=15.0,
                        help='wall seconds the executor may take for the whole trajectory')
    parser.add_argument('--timeout', type=float, default=600.0, help='seconds per wait')
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Run the demo; exit 0 when the plan succeeded and the executor finished it."""
    args = build_parser().parse_args(argv)
    part = args.part.resolve()
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    with domain_id() as domain:   # a ROS domain no other run on this machine uses
        return run_demo(args, part, out, ros_environment(out / 'ros_log', domain))


def run_demo(args: argparse.Namespace, part: Path, out: Path, env: dict) -> int:
    """Start both nodes, plan and execute, stop the nodes."""
    processes = []
    try:
        processes.append(start_node('curved_deposition.ros.planner_node', [
            f'allowed_directories:=["{part.parent}"]', f'output_directory:={out}'],
            out / 'planner.log', env))
        processes.append(start_node('curved_deposition.ros.executor_node', [
            f'max_run_s:={args.max_run}'], out / 'executor.log', env))
        status = call_and_watch(args, part)
    finally:
        for process in processes:
            stop_node(process)
    print(f'demo: node logs in {out}/planner.log and {out}/executor.log')
    return status


if __name__ == '__main__':
    sys.exit(main())
