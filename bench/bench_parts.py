# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Plan the acceptance parts and print the paper's Table II style figures per part.

Usage: .venv/bin/python bench/bench_parts.py [--ring-method offset|geodesic] [--layer-method ...]
Prints, per part: faces, layers (curved/flat), path length, volume ratio (ours and the paper's),
coverage, containment, ring and layer spacing, travel moves and seconds per stage.
"""

import argparse
import time
import tracemalloc

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.quality import coverage, layer_spacing, max_outside
from curved_deposition.pipeline import plan_mesh

PARTS = {
    'sphere_3.2': parts.sphere,
    'icosahedron_3': parts.icosahedron,
    'domed_star_10x13': parts.domed_star,
    'spinning_top': parts.spinning_top,
    'queen': parts.queen,
    'flat_top_dome_20': parts.flat_top_dome,
    'dome_shell_50': parts.dome_shell,
    'hemisphere_shell_50x3': lambda: parts.dome_shell(50.0, 3.0),
    'box_8x6x3': parts.box,
}


def main() -> None:
    """Plan each part with the given overrides and print one row per part."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--ring-method')
    parser.add_argument('--layer-method')
    parser.add_argument('--flatten-method')
    parser.add_argument('--only', nargs='*', help='part names to run')
    args = parser.parse_args()
    config = PlannerConfig.load(ring_method=args.ring_method, layer_method=args.layer_method,
                                flatten_method=args.flatten_method)
    print(f'layer_method={config.layer_method} flatten_method={config.flatten_method} '
          f'ring_method={config.ring_method}')
    header = ('part', 'faces', 'layers', 'curved', 'length_mm', 'vol_ratio', 'paper_ratio',
              'coverage', 'outside_mm', 'layer_p5', 'layer_p95', 'travel', 'seconds', 'peak_MiB')
    print(' '.join(f'{h:>12}' for h in header))
    for name, make in PARTS.items():
        if args.only and name not in args.only:
            continue
        mesh = make()
        tracemalloc.start()
        start = time.perf_counter()
        plan = plan_mesh(mesh, config)
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
        tracemalloc.stop()
        s = plan.summary
        spacing = layer_spacing(plan.layers)
        row = (name, s['faces'], s['layers'], s['curved_layers'], f"{s['path_length_mm']:.1f}",
               f"{s['volume_ratio']:.4f}", f"{s['paper_volume_ratio']:.4f}",
               f'{coverage(mesh, plan.toolpath):.4f}', f'{max_outside(mesh, plan.toolpath):.3f}',
               f"{spacing.get('p5', float('nan')):.3f}", f"{spacing.get('p95', float('nan')):.3f}",
               s['travel_moves'], f'{seconds:.1f}', f'{peak:.0f}')
        print(' '.join(f'{str(v):>12}' for v in row), flush=True)
        print('   stage seconds:', s['stage_seconds'], flush=True)


if __name__ == '__main__':
    main()
