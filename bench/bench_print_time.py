# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Print time against a slicer: robot motion per part analog and robot, beside CuraEngine's estimate.

For every part analog (the bundled domed star STL and the generated sphere, icosahedron,
spinning top, queen and 20 mm flat-top dome; issue 25's families: a 12 mm star with a 25 deg
top, a 10 mm icosahedron, a 30 mm flat-top dome, a 20 mm queen standing Z up and lying Y up)
it plans the path at the default settings, then the UR5, the UR10 and the hexapod at their
default placements, and prints: the bead length, the motion time along the path (the print;
the approach from home and the retreat, like a printer's homing, apart in ``+moves``), that
time over CuraEngine's estimate at the same print speed (``/cura``), the bead rate over the
print speed (``print_speed_ratio``), the share of the bead laid within +-5 % of the print speed,
the axis deviation from the layer normal (max, p95), the limit that binds where the nozzle is
slow (in which joint, and what that joint would need at the print speed over its limit); and
CuraEngine 4.13's print-time estimate (``;TIME_ELAPSED``) for the
same STL at 0.4 mm layers and lines, 100 % infill, at its default speeds and at the robots'
print speed (bench/cura.py; CuraEngine's paths are many separate layers with travel moves).
With ``--jerk-methods fir,ruckig`` each robot runs once per jerk pass after TOPP-RA
(``timing.jerk_method``) and the row adds the worst finite-difference limit usage and the
timing's wall time (TOPP-RA, jerk pass and repairs).

Run: .venv/bin/python bench/bench_print_time.py [--parts star,dome] [--robots ur5,hexapod]
     [--no-cura] [--jerk-methods fir,ruckig] [--axis-method gaussian]
"""

import argparse
import math
from pathlib import Path
import tempfile
import time

import trimesh

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.pipeline import plan_file, plan_mesh
from curved_deposition.robot.joints import plan_joints
from curved_deposition.robot.registry import load_robot

SAMPLE = Path(__file__).resolve().parents[1] / 'samples' / 'domed_star.stl'
PARTS = {'star': lambda: trimesh.load(SAMPLE), 'sphere': parts.sphere,
         'icosahedron': parts.icosahedron, 'top': parts.spinning_top, 'queen': parts.queen,
         'dome': parts.flat_top_dome,
         'star12': lambda: parts.domed_star(12.0, 12.0, 2.2, 0.8),     # 25 deg at the tips
         'star12_steep': lambda: parts.domed_star(12.0, 12.0, 3.6, 0.8),   # 43 deg
         'ico10': lambda: parts.icosahedron(10.0, 0.4),
         'dome30': lambda: parts.flat_top_dome(30.0, 4.0, 4.0, 0.8),
         'queen20': lambda: parts.queen(20.0, 24.0, 0.8),
         'queen20_y': lambda: lying(parts.queen(20.0, 24.0, 0.8))}
ROBOTS = ('ur5', 'ur10', 'hexapod')


def lying(mesh: trimesh.Trimesh, angle: float = -math.pi / 2) -> trimesh.Trimesh:
    """Return the mesh turned so that its +Z becomes +Y (planned Y up, as the file says)."""
    mesh = mesh.copy()
    mesh.apply_transform(trimesh.transformations.rotation_matrix(angle, [1, 0, 0]))
    return mesh


def cura_seconds(mesh: trimesh.Trimesh, name: str, folder: Path, speed: float) -> tuple:
    """Return CuraEngine's estimates (s) at its default speeds and at ``speed`` mm/s."""
    from cura import slice_stl          # bench/cura.py: installs CuraEngine when missing
    stl = folder / f'{name}.stl'
    mesh.export(stl)
    return (slice_stl(stl, folder / 'default').print_s,
            slice_stl(stl, folder / 'print_speed', speed_mm_s=speed).print_s)


def planned(mesh: trimesh.Trimesh, name: str, config: PlannerConfig, folder: Path):
    """Plan the part; a ``_y`` part from an STL file read Y up (the loader turns it Z up)."""
    if not name.endswith('_y'):
        return plan_mesh(mesh, config)
    stl = folder / f'{name}_file.stl'
    mesh.export(stl)
    return plan_file(stl, config.with_overrides(up_axis='y'))


def main() -> None:
    """Print one row per part and robot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--parts', default=','.join(PARTS), help='comma-separated subset')
    parser.add_argument('--robots', default=','.join(ROBOTS), help='comma-separated subset')
    parser.add_argument('--no-cura', action='store_true', help='skip CuraEngine')
    parser.add_argument('--jerk-methods', default='', help='e.g. fir,ruckig (default: YAML)')
    parser.add_argument('--axis-method', default=None, help='least_acceleration | gaussian')
    args = parser.parse_args()
    unknown = sorted(set(args.parts.split(',')) - set(PARTS))
    if unknown:
        parser.error(f'unknown part {", ".join(unknown)}; choose from {", ".join(PARTS)}')
    config = PlannerConfig.load(axis_method=args.axis_method)
    methods = args.jerk_methods.split(',') if args.jerk_methods else [None]
    robots = {(name, method): load_robot(name, timing_jerk_method=method)
              for name in args.robots.split(',') for method in methods}
    print(f'{"part":12} {"robot":8} {"jerk":6} {"usage":>5} {"time s":>6} {"bead mm":>8} '
          f'{"motion s":>9} {"+moves":>6} {"/cura":>6} {"ratio":>6} {"at 20":>6} '
          f'{"axis max/p95 deg":>16} {"binds where slow":>34} {"plan s":>7} {"cura s":>7} '
          f'{"cura@20 s":>9}')
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.parts.split(','):
            mesh = PARTS[name]()
            toolpath = planned(mesh, name, config, Path(tmp)).toolpath
            speed = next(iter(robots.values())).config.print_speed_mm_s
            upright = lying(mesh, math.pi / 2) if name.endswith('_y') else mesh   # as printed
            cura = (None, None) if args.no_cura else cura_seconds(upright, name, Path(tmp),
                                                                  speed)
            for (robot_name, _), robot in robots.items():
                start = time.perf_counter()
                s = plan_joints(toolpath, robot).summary()
                worst = max(s['limit_usage'].values())
                print_s = s['path_duration_s']
                binding = s['binding']
                where = (f'{binding["limit"]} {binding["joint"]} '
                         f'({binding["share_of_slow_time"]:.0%}, layers {binding["layers"]}, '
                         f'needs {binding["needed_over_limit"]:.1f}x)'
                         if 'limit' in binding else '-')
                print(f'{name:12} {robot_name:8} {robot.config.timing_jerk_method:6} '
                      f'{worst:5.3f} {s["parameterisation_seconds"]:6.1f} {s["bead_mm"]:8.1f} '
                      f'{print_s:9.1f} {s["duration_s"] - print_s:6.1f} '
                      f'{"-" if cura[1] is None else format(print_s / cura[1], ".2f"):>6} '
                      f'{s["print_speed_ratio"]:6.3f} {s["bead_share_at_print_speed"]:6.2f} '
                      f'{s["axis_deviation_max_deg"]:7.1f}/{s["axis_deviation_p95_deg"]:<8.1f} '
                      f'{where:>34} {time.perf_counter() - start:7.1f} '
                      f'{"-" if cura[0] is None else format(cura[0], ".0f"):>7} '
                      f'{"-" if cura[1] is None else format(cura[1], ".0f"):>9}', flush=True)


if __name__ == '__main__':
    main()
