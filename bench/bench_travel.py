# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Travel and sub-volumes on real meshes (../shared/meshes) and the issue-13 generated parts.

Usage: .venv/bin/python bench/bench_travel.py [--only NAME ...]
Prints, per part: faces, sub-volumes (flat / curved / mixed), layers, travel moves, travel
length, the longest depositing connection, volume ratio, clearance conflicts and seconds.
Each plan runs in its own process with a time-out; a refusal prints its one line.
"""

import argparse
import json
from pathlib import Path
import subprocess
import sys

SHARED = Path(__file__).resolve().parents[2] / 'shared' / 'meshes'
# name: (file in ../shared/meshes or a parts.py call, overrides); distorted_a is 196 mm tall,
# planned at 2 mm as in test_shared_meshes.py
CASES = {
    'star_tree_topper': ('a_star_tree_topper_20mm.stl', {}),
    'staunton_pawn_z_up': ('c_bench_0010k_staunton_pawn.stl', {}),
    'distorted_a_2mm': ('c_bench_0001k_distorted_a.obj', {'layer_height_mm': 2.0,
                                                          'spacing_mm': 2.0}),
    'hole_wall': ('d_hole_degenerate_faces.obj', {}),
    'strand_ball_94k': ('c_bench_0094k_ball.stl', {}),
    'ribbed_dome': ('parts.ribbed_dome()', {}),
    'cone_with_peg': ('parts.cone_with_peg()', {}),
    'slab_with_bosses': ('parts.slab_with_bosses()', {}),
    'hemisphere_shell_r25_3mm': ('parts.dome_shell(50.0, 3.0)', {}),
}
TIMEOUT_S = 900
CHILD = """
import json, sys, time
from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanError
from curved_deposition.geometry import parts
from curved_deposition.pipeline import plan_file, plan_mesh
source, overrides = sys.argv[1], json.loads(sys.argv[2])
config = PlannerConfig.load(**overrides)
start = time.perf_counter()
try:
    plan = (plan_mesh(eval(source), config) if source.startswith('parts.')
            else plan_file(source, config))
except PlanError as exc:
    print(json.dumps({'refused': str(exc)}))
    sys.exit(0)
s = plan.summary
kinds = [v['kind'] for v in s['sub_volumes']]
print(json.dumps({'faces': s['faces'], 'sub_volumes': len(kinds),
                  'kinds': '/'.join(str(kinds.count(k)) for k in ('flat', 'curved', 'mixed')),
                  'layers': s['layers'], 'travel': s['travel_moves'],
                  'travel_mm': round(s['travel_length_mm'], 1),
                  'bridge_mm': round(s['max_bridge_mm'], 3),
                  'volume_ratio': round(s['volume_ratio'], 3),
                  'conflicts': s['clearance_conflicts'],
                  'seconds': round(time.perf_counter() - start, 1)}))
"""


def run(source: str, overrides: dict) -> dict:
    """Plan one case in a child process and return its figures (or the refusal)."""
    try:
        done = subprocess.run([sys.executable, '-c', CHILD, source, json.dumps(overrides)],
                              capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return {'refused': f'timed out after {TIMEOUT_S} s'}
    lines = done.stdout.strip().splitlines()
    return json.loads(lines[-1]) if lines else {'refused': done.stderr.strip()[-300:]}


def main() -> None:
    """Print one row per case."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--only', nargs='*', help='case names to run')
    args = parser.parse_args()
    print('| part | faces | sub-volumes (flat/curved/mixed) | layers | travel moves | travel mm '
          '| longest bridge mm | volume ratio | clearance conflicts | s |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |')
    for name, (source, overrides) in CASES.items():
        if args.only and name not in args.only:
            continue
        path = source if source.startswith('parts.') else str(SHARED / source)
        if not source.startswith('parts.') and not Path(path).is_file():
            print(f'| {name} | (not in {SHARED}) |')
            continue
        r = run(path, overrides)
        if 'refused' in r:
            print(f"| {name} | refused: {r['refused']} |")
            continue
        print(f"| {name} | {r['faces']} | {r['sub_volumes']} ({r['kinds']}) | {r['layers']} | "
              f"{r['travel']} | {r['travel_mm']} | {r['bridge_mm']} | {r['volume_ratio']} | "
              f"{r['conflicts']} | {r['seconds']} |", flush=True)


if __name__ == '__main__':
    main()
