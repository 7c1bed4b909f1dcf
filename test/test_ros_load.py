# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The planner node under load and faults: many calls, two at once, a huge part, a crash.

Small generated parts keep each plan well under a second, so the module stays around a minute.
Each test has its own ROS domain and stops every process it started (conftest.py).
"""

from pathlib import Path
import signal
import time

import numpy as np
import pytest
import trimesh

from curved_deposition.ros.client import call_service, CallFailed
from curved_deposition_interfaces.srv import PlanDeposition

PLANNER = 'curved_deposition.ros.planner_node'
DATA = Path(__file__).resolve().parent / 'data'
TINY = {'layer_height_m': 0.001, 'spacing_m': 0.001}     # 4 x 4 x 2 mm box: ~0.2 s a plan
DISCOVERY_SETTLE_S = 1.0
REQUESTS = 50
MEMORY_GROWTH_MAX = 0.10


@pytest.fixture
def parts_dir(tmp_path) -> Path:
    """Write the tiny box, a slower sphere and a garbage file; return their folder."""
    folder = tmp_path / 'parts'
    folder.mkdir()
    trimesh.creation.box((4.0, 4.0, 2.0)).export(folder / 'box.stl')
    trimesh.creation.icosphere(4, radius=4.0).export(folder / 'ball.stl')
    (folder / 'garbage.stl').write_bytes(b'solid broken\nfacet normal 0 0 1\nouter loop\n')
    return folder


def start_planner(start_node, tmp_path: Path, parts_dir: Path, *extra: str):
    """Start a planner reading parts_dir and writing into tmp_path/out."""
    return start_node(PLANNER, '-p', f'allowed_directories:=["{parts_dir}"]',
                      '-p', f'output_directory:={tmp_path}/out', *extra)


def service_client(ros_client, planner):
    """Return a plan_deposition client matched both ways with the planner."""
    client = ros_client.node.create_client(PlanDeposition, 'plan_deposition')
    assert client.wait_for_service(timeout_sec=30.0), planner.tail()
    settled = time.monotonic() + DISCOVERY_SETTLE_S
    ros_client.spin_until(lambda: time.monotonic() > settled, 10, 'discovery', planner)
    return client


def rss_mib(pid: int) -> float:
    """Return the resident memory of a process (MiB)."""
    status = Path(f'/proc/{pid}/status').read_text()
    return int(status.split('VmRSS:')[1].split()[0]) / 1024


def test_fifty_requests_with_bad_ones_between_keep_memory_flat(start_node, ros_client, tmp_path,
                                                               parts_dir):
    planner = start_planner(start_node, tmp_path, parts_dir)
    client = service_client(ros_client, planner)
    good = PlanDeposition.Request(part_path=str(parts_dir / 'box.stl'), **TINY)
    bad = [(PlanDeposition.Request(part_path=str(parts_dir / 'garbage.stl')),
            PlanDeposition.Response.BAD_MESH),
           (PlanDeposition.Request(part_path=str(parts_dir / 'missing.stl')),
            PlanDeposition.Response.FILE_NOT_FOUND),
           (PlanDeposition.Request(part_path='/etc/hostname'),
            PlanDeposition.Response.NOT_ALLOWED)]
    memory, start = {}, time.monotonic()
    for i in range(1, REQUESTS + 1):
        reply = call_service(ros_client.executor, client, good, 60)
        assert reply.success and reply.error_code == reply.SUCCESS, reply.message
        assert len(reply.path.poses) == 0 and len(reply.trajectory.points) == 0
        if i in (5, REQUESTS):
            memory[i] = rss_mib(planner.process.pid)
        request, code = bad[i % len(bad)]
        reply = call_service(ros_client.executor, client, request, 60)
        assert not reply.success and reply.error_code == code, reply.message
    elapsed = time.monotonic() - start
    print(f'{2 * REQUESTS} calls in {elapsed:.1f} s; planner RSS after the 5th good plan '
          f'{memory[5]:.0f} MiB, after the {REQUESTS}th {memory[REQUESTS]:.0f} MiB')
    assert memory[REQUESTS] <= memory[5] * (1 + MEMORY_GROWTH_MAX), memory
    assert len(list((tmp_path / 'out').iterdir())) == REQUESTS   # one folder per good plan


def test_two_requests_at_once_one_is_refused_busy_none_lost(start_node, ros_client, tmp_path,
                                                            parts_dir):
    planner = start_planner(start_node, tmp_path, parts_dir)
    first, second = service_client(ros_client, planner), service_client(ros_client, planner)
    request = PlanDeposition.Request(part_path=str(parts_dir / 'ball.stl'),
                                     layer_height_m=0.0008, spacing_m=0.0008)
    futures = [first.call_async(request), second.call_async(request)]
    ros_client.spin_until(lambda: all(f.done() for f in futures), 120, 'both replies', planner)
    replies = [f.result() for f in futures]
    codes = sorted(r.error_code for r in replies)
    assert codes == [PlanDeposition.Response.SUCCESS, PlanDeposition.Response.BUSY], \
        [r.message for r in replies]
    busy = next(r for r in replies if not r.success)
    assert busy.message.startswith('planner busy: planning'), busy.message


def million_face_stl(path: Path) -> Path:
    """Write a binary STL of 1,000,000 triangles (a strip of unit right triangles)."""
    count = 1_000_000
    record = np.zeros(count, dtype=[('normal', '<f4', 3), ('v', '<f4', (3, 3)),
                                    ('attribute', '<u2')])
    k = np.arange(count)
    corner = np.column_stack([k % 1000, k // 1000, np.zeros(count)])
    record['normal'][:, 2] = 1.0
    record['v'][:, 0] = corner
    record['v'][:, 1] = corner + [1.0, 0.0, 0.0]
    record['v'][:, 2] = corner + [0.0, 1.0, 0.0]
    with open(path, 'wb') as stream:
        stream.write(bytes(80) + np.uint32(count).tobytes() + record.tobytes())
    return path


def test_a_million_face_part_is_refused_within_the_limits(start_node, ros_client, tmp_path,
                                                          parts_dir):
    planner = start_planner(start_node, tmp_path, parts_dir, '-p', 'max_faces:=500000')
    client = service_client(ros_client, planner)
    huge = million_face_stl(parts_dir / 'million.stl')
    start = time.monotonic()
    reply = call_service(ros_client.executor, client,
                         PlanDeposition.Request(part_path=str(huge)), 60)
    elapsed = time.monotonic() - start
    peak = int(Path(f'/proc/{planner.process.pid}/status').read_text()
               .split('VmHWM:')[1].split()[0]) / 1024
    print(f'1M-face part refused in {elapsed:.1f} s, planner peak RSS {peak:.0f} MiB')
    assert reply.error_code == reply.BAD_MESH, reply.message
    assert '1000000 faces exceed max_faces = 500000' in reply.message
    assert elapsed < 30.0
    ok = call_service(ros_client.executor, client,
                      PlanDeposition.Request(part_path=str(parts_dir / 'box.stl'), **TINY), 60)
    assert ok.success, ok.message


def test_planner_killed_while_a_client_waits_gives_an_error_then_restarts(
        start_node, ros_client, ros_env, tmp_path, parts_dir, monkeypatch):
    # A short DDS participant lease so the client notices the killed server in ~2 s, not ~18 s.
    monkeypatch.setitem(ros_env, 'FASTRTPS_DEFAULT_PROFILES_FILE',
                        str(DATA / 'fastdds_short_lease.xml'))
    planner = start_planner(start_node, tmp_path, parts_dir)
    client = service_client(ros_client, planner)
    slow = PlanDeposition.Request(part_path=str(parts_dir / 'ball.stl'),
                                  layer_height_m=0.0003, spacing_m=0.0003)
    killer_at = time.monotonic() + 1.0
    timer = ros_client.node.create_timer(
        0.1, lambda: time.monotonic() > killer_at and planner.alive() and
        planner.process.send_signal(signal.SIGKILL))
    start = time.monotonic()
    with pytest.raises(CallFailed, match='went away before replying'):
        call_service(ros_client.executor, client, slow, 120)
    waited = time.monotonic() - start
    ros_client.node.destroy_timer(timer)
    print(f'client got an error {waited - 1.0:.1f} s after the planner was killed')
    assert not planner.alive() and planner.process.returncode == -signal.SIGKILL
    assert waited < 15.0

    restarted = start_planner(start_node, tmp_path, parts_dir)
    assert client.wait_for_service(timeout_sec=30.0), restarted.tail()
    reply = call_service(ros_client.executor, client,
                         PlanDeposition.Request(part_path=str(parts_dir / 'box.stl'), **TINY), 60)
    assert reply.success, reply.message
