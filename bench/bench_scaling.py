# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Time and peak memory per planner stage for parts from ~1k to ~100k faces.

Usage: .venv/bin/python bench/bench_scaling.py
Parts: subdivided 20 mm spheres (1k, 10k, 100k faces) and, where ../shared/meshes exists, the
c_bench_* meshes. Each plan runs in its own process so peak RSS is that plan's alone.
"""

from concurrent.futures import ProcessPoolExecutor
import json
from pathlib import Path
import resource
import time

SHARED = Path(__file__).resolve().parents[2] / 'shared' / 'meshes'


def run(job):
    """Plan one part in this (fresh) process; return its figures."""
    name, source = job
    from curved_deposition.geometry import parts
    from curved_deposition.config import PlannerConfig
    from curved_deposition.pipeline import plan_file, plan_mesh
    config = PlannerConfig.load(up_axis='y' if 'pawn' in name else 'z')
    start = time.perf_counter()
    if isinstance(source, int):
        plan = plan_mesh(parts.subdivided_sphere(source), config)
    else:
        plan = plan_file(source, config)
    seconds = time.perf_counter() - start
    s = plan.summary
    return {'part': name, 'faces': s['faces'], 'layers': s['layers'],
            'path_points': s['path_points'], 'volume_ratio': round(s['volume_ratio'], 4),
            'seconds': round(seconds, 1), 'peak_rss_MiB': round(
                resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
            'stage_seconds': s['stage_seconds'], 'stage_peak_rss_MiB': s['stage_peak_rss_mib']}


def main() -> None:
    """Run every part in a separate worker process, one at a time."""
    jobs = [(f'sphere_{n // 1000}k', n) for n in (1000, 10000, 100000)]
    if SHARED.is_dir():
        jobs += [(p.stem, str(p)) for p in sorted(SHARED.glob('c_bench_*'))]
    for job in jobs:
        with ProcessPoolExecutor(max_workers=1) as pool:
            try:
                print(json.dumps(pool.submit(run, job).result()), flush=True)
            except Exception as exc:  # a part the planner refuses is a figure too
                print(json.dumps({'part': job[0], 'error': str(exc)}), flush=True)


if __name__ == '__main__':
    main()
