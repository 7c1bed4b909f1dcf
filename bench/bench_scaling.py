# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Planning time and peak memory from 1k to 1M faces, with the fitted exponent of time in faces.

Usage: nice -n 10 .venv/bin/python bench/bench_scaling.py [--faces 1000 10000 ...] [--only ...]
Two families of the same geometry at growing resolution: a 20 mm geodesic sphere and a 200 mm
bar (10 mm wide, a 2 mm slab under a 3 mm half-elliptic top: a 200 mm part whose path, ~55 m,
plans in seconds).  Each plan runs in its own fresh process, so its peak RSS is that plan's
alone, plus the peaks of the helper processes it shares layers with (``parallel``).  Per
family it prints the least-squares slope of log(seconds) over log(faces) for the sizes from 10k
faces up (the acceptance: at most 1.2) and the largest peak RSS (under 4 GB at 1M faces).  The
time of a part of fixed shape is mostly the path, which the volume sets, not the faces.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import math
from pathlib import Path
import re
import resource
import time

import numpy as np

BAR_MM = (200.0, 10.0, 2.0, 3.0)  # length, width, slab and top height of the 200 mm bar


def make(family: str, faces: int):
    """Return the family's part meshed with about ``faces`` triangles."""
    from curved_deposition.geometry import parts
    if family == 'sphere_20':
        return parts.subdivided_sphere(faces)
    return bar(faces)


def bar(faces: int):
    """Return the 200 mm bar: a grid-triangulated curved top over a slab, ~``faces`` faces."""
    from curved_deposition.geometry import parts
    length, width, slab, top = BAR_MM
    rows = max(2, round(math.sqrt(faces / (4.0 * length / width))))
    columns = round(rows * length / width)
    x, y = np.meshgrid(np.linspace(-length / 2, length / 2, columns + 1),
                       np.linspace(-width / 2, width / 2, rows + 1), indexing='ij')
    plane = np.column_stack([x.ravel(), y.ravel()])
    corner = (np.arange(columns)[:, None] * (rows + 1) + np.arange(rows)[None]).ravel()
    faces_2d = np.concatenate([np.stack([corner, corner + rows + 1, corner + rows + 2], axis=1),
                               np.stack([corner, corner + rows + 2, corner + 1], axis=1)])
    height = slab + top * np.sqrt(np.clip(1.0 - (2.0 * plane[:, 1] / width) ** 2, 0.0, 1.0))
    return parts.height_field_prism(plane, faces_2d, height, width / rows)


def run(job) -> dict:
    """Plan one part in this fresh process; return its size, seconds and peak memory."""
    family, faces = job
    from curved_deposition.config import PlannerConfig
    from curved_deposition.pipeline import plan_mesh
    mesh = make(family, faces)
    start = time.perf_counter()
    s = plan_mesh(mesh, PlannerConfig.load()).summary
    seconds, helpers = time.perf_counter() - start, helpers_peak_mib()
    return {'part': family, 'faces': s['faces'], 'layers': s['layers'],
            'path_points': s['path_points'], 'volume_ratio': round(s['volume_ratio'], 4),
            'travel': s['travel_moves'], 'seconds': round(seconds, 2),
            'peak_rss_MiB': round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
                                  + helpers),
            'helpers_peak_rss_MiB': round(helpers),
            'stage_seconds': s['stage_seconds']}


def helpers_peak_mib() -> float:
    """Sum of the peak RSS (VmHWM) of this process's live children, the planning helpers, MiB.

    A sum of peaks: at most what they held at once.
    """
    total = 0.0
    for task in Path('/proc/self/task').iterdir():
        for pid in (task / 'children').read_text().split():
            status = Path(f'/proc/{pid}/status').read_text()
            total += int(re.search(r'VmHWM:\s+(\d+) kB', status).group(1)) / 1024
    return total


def exponent(rows: list) -> float:
    """Least-squares slope of log(seconds) against log(faces) over rows from 10k faces up."""
    big = [r for r in rows if r['faces'] >= 10000 and 'seconds' in r]
    if len(big) < 2:
        return float('nan')
    return float(np.polyfit(np.log([r['faces'] for r in big]),
                            np.log([r['seconds'] for r in big]), 1)[0])


def main() -> None:
    """Plan every family at every size, one fresh process each; print rows and the fits."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--faces', type=int, nargs='*',
                        default=[1000, 10000, 100000, 1000000])
    parser.add_argument('--only', nargs='*', default=['sphere_20', 'bar_200'])
    args = parser.parse_args()
    for family in args.only:
        rows = []
        for faces in args.faces:
            with ProcessPoolExecutor(max_workers=1) as pool:
                try:
                    rows.append(pool.submit(run, (family, faces)).result())
                except Exception as exc:  # a part the planner refuses is a figure too
                    rows.append({'part': family, 'faces': faces, 'error': str(exc)})
            print(json.dumps(rows[-1]), flush=True)
        peak = max((r.get('peak_rss_MiB', 0) for r in rows), default=0)
        print(f'{family}: time ~ faces^{exponent(rows):.2f} from 10k faces up; '
              f'peak RSS {peak} MiB', flush=True)


if __name__ == '__main__':
    main()
