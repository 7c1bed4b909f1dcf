# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Layers shared between the planning process and a helper: the same plan, errors, cancel."""

from functools import partial
import os
import signal
import time

import numpy as np
from parallel_jobs import keep_pid, kept_pid
import pytest
import trimesh

from curved_deposition import parallel
from curved_deposition.config import PlannerConfig, typed_value
from curved_deposition.errors import PlanCancelled, PlanError
from curved_deposition.geometry import parts
from curved_deposition.pipeline import plan_mesh, PRELOAD

SELF = '/proc/self'   # os.readlink of it names the process that ran the job


def ready_helper() -> int:
    """Return the pid of a helper ready for jobs, started if need be (imports take ~1.3 s)."""
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        last = parallel.ordered_map(os.readlink, [SELF, SELF], 2, lambda fraction: None,
                                    PRELOAD)[-1]
        if int(last) != os.getpid():        # a ready helper takes the last (odd) job
            return int(last)
        time.sleep(0.2)
    raise AssertionError('no helper got ready within 60 s')


def test_jobs_are_shared_and_come_back_in_order():
    helper = ready_helper()
    done = []
    pids = parallel.ordered_map(os.readlink, [SELF] * 40, 2, done.append)
    assert int(pids[1]) == helper and int(pids[0]) == os.getpid()   # each takes its first
    assert {int(p) for p in pids} <= {helper, os.getpid()}
    assert done[-1] == 1.0 and done == sorted(done)
    assert parallel.ordered_map(abs, list(range(-20, 20)), 2, done.append) == [
        abs(k) for k in range(-20, 20)]


def test_an_error_in_a_helper_reaches_the_caller_unchanged():
    ready_helper()
    with pytest.raises(PlanError) as raised:      # the helper's job fails, this process's not
        parallel.ordered_map(partial(typed_value, 'bool'), [True, 'yes'], 2, lambda f: None)
    assert str(raised.value) == "expected true or false, got 'yes'"


def test_a_cancel_stops_a_busy_helper_at_once_and_progress_goes_on_meanwhile():
    helper = ready_helper()
    calls = []

    def progress(fraction):
        calls.append(fraction)
        if len(calls) == 3:             # after this process's job, two heartbeats
            raise PlanCancelled('cancelled')

    start = time.monotonic()
    with pytest.raises(PlanCancelled):
        parallel.ordered_map(time.sleep, [0.0, 60.0], 2, progress)
    assert time.monotonic() - start < 1.0
    with pytest.raises(ProcessLookupError):
        os.kill(helper, 0)                      # killed and reaped, not sleeping on
    assert calls == [0.5, 0.5, 0.5]


def test_later_jobs_run_where_the_earlier_ones_did_and_find_what_they_kept():
    helper = ready_helper()
    with parallel.Pool(2) as pool:
        pids = pool.run(keep_pid, [(pool.token, k) for k in range(12)], lambda f: None)
        assert pool.shared and set(pids) == {helper, os.getpid()}
        picked = (11, 0, 5, 6)
        again = pool.run_where(kept_pid, [(k, (pool.token, k)) for k in picked], lambda f: None)
        assert again == [(pids[k], pids[k]) for k in picked]
    with parallel.Pool(2) as later:                   # what they kept is dropped everywhere
        found = later.run(kept_pid, [(pool.token, k) for k in range(12)], lambda f: None)
    assert {pid for pid, _ in found} == {helper, os.getpid()}
    assert all(kept is None for _, kept in found)


def test_a_dead_helpers_later_jobs_run_here_and_find_nothing_kept():
    helper = ready_helper()
    with parallel.Pool(2) as pool:
        pids = pool.run(keep_pid, [(pool.token, k) for k in range(12)], lambda f: None)
        os.kill(helper, signal.SIGKILL)
        again = pool.run_where(kept_pid, [(k, (pool.token, k)) for k in range(12)],
                               lambda f: None)
    here = [k for k in range(12) if pids[k] == os.getpid()]
    there = [k for k in range(12) if pids[k] == helper]
    assert here and there
    assert all(again[k] == (os.getpid(), os.getpid()) for k in here)
    assert all(again[k] == (os.getpid(), None) for k in there)   # run here: to be redone


@pytest.mark.parametrize('make, kind', [(parts.domed_star, 'curved'),
                                        (partial(parts.box, 12.0, 8.0, 4.2), 'flat'),
                                        (partial(parts.cone_with_peg, 20.0, 15.0, 4.0),
                                         'curved')])
def test_the_plan_is_the_same_with_a_helper_bit_for_bit(make, kind):
    """Also where layers end off their seams (the big cone's): the layers above are redone."""
    mesh = make()
    alone = plan_mesh(mesh, PlannerConfig.load(workers=1))
    ready_helper()
    shared = plan_mesh(mesh, PlannerConfig.load(workers=2, workers_min_path_m=0.0))
    assert alone.summary[f'{kind}_layers'] > 1
    assert shared.summary['layers'] == alone.summary['layers']
    assert shared.summary['volume_ratio'] == alone.summary['volume_ratio']
    for name in ('points', 'axes', 'layer', 'extrude'):
        assert np.array_equal(getattr(shared.toolpath, name), getattr(alone.toolpath, name))


def random_part(seed: int) -> trimesh.Trimesh:
    """Return a seeded random torus, box or ellipsoid of 4-10 mm, turned at random, on the bed."""
    rng = np.random.default_rng(seed)
    size = rng.uniform(4.0, 10.0)
    mesh = [trimesh.creation.torus(major_radius=size / 2, minor_radius=size / 6),
            trimesh.creation.box(extents=rng.uniform(3.0, 10.0, 3)),
            trimesh.creation.icosphere(subdivisions=3, radius=size / 2)][seed % 3]
    mesh.apply_scale(rng.uniform(0.6, 1.4, 3))
    mesh.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
    return mesh.apply_translation(-mesh.bounds[0])


@pytest.mark.parametrize('seed', range(6))
def test_random_parts_plan_the_same_with_a_helper(seed):
    mesh = random_part(seed)
    alone = plan_mesh(mesh, PlannerConfig.load(workers=1))
    ready_helper()
    shared = plan_mesh(mesh, PlannerConfig.load(workers=2, workers_min_path_m=0.0))
    assert np.array_equal(shared.toolpath.points, alone.toolpath.points)
    assert np.array_equal(shared.toolpath.extrude, alone.toolpath.extrude)
