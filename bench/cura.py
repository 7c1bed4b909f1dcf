# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Slice an STL with CuraEngine 4.13 as the reference slicer the benches compare against.

``slice_stl`` installs Debian's ``cura-engine`` and extracts the printer definitions of the
``cura`` package (``apt-get download cura``, ``dpkg-deb -x``) when they are missing, then slices
at the given layer height and line width with 100 % infill and reads CuraEngine's own print-time
estimate (the last ``;TIME_ELAPSED:`` line; the header's ``;TIME:`` is a placeholder).
CuraEngine does not re-derive dependent settings from ``-s`` values, so every width, speed and
100 %-infill setting that the Cura front end would derive is set explicitly here.
"""

from dataclasses import dataclass
import os
from pathlib import Path
import re
import shutil
import subprocess
import tempfile
import time

import numpy as np
import trimesh

DEFINITIONS = Path('/usr/share/cura/resources/definitions')
CACHE = Path(tempfile.gettempdir()) / 'cura-definitions'
APT_LOCK = '/tmp/apt.lock'
SPEED_KEYS = ('speed_print', 'speed_infill', 'speed_wall', 'speed_wall_0', 'speed_wall_x',
              'speed_topbottom', 'speed_layer_0', 'speed_print_layer_0')
WIDTH_KEYS = ('line_width', 'wall_line_width', 'wall_line_width_0', 'wall_line_width_x',
              'skin_line_width', 'infill_line_width', 'roofing_line_width',
              'skirt_brim_line_width', 'support_line_width')


@dataclass(frozen=True)
class CuraResult:
    """One CuraEngine run: wall_s = seconds CuraEngine ran, print_s = its print-time estimate."""

    wall_s: float
    print_s: float
    gcode: Path


def _apt(*args: str, cwd: Path | None = None) -> None:
    """Run one apt command under the machine's shared apt lock."""
    subprocess.run(['flock', APT_LOCK, *args], check=True, cwd=cwd,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _engine() -> str:
    """Return the CuraEngine executable, installing Debian's cura-engine if it is missing."""
    found = shutil.which('CuraEngine')
    if found is None:
        _apt('apt-get', 'install', '-y', '-qq', 'cura-engine')
        found = shutil.which('CuraEngine')
    if found is None:
        raise RuntimeError('CuraEngine not found after apt-get install cura-engine')
    return found


def definitions_dir() -> Path:
    """Return the folder with fdmprinter.def.json, extracting the cura package when needed."""
    for folder in (DEFINITIONS, CACHE / DEFINITIONS.relative_to('/')):
        if (folder / 'fdmprinter.def.json').is_file():
            return folder
    with tempfile.TemporaryDirectory() as tmp:
        _apt('apt-get', 'download', 'cura', cwd=Path(tmp))
        deb = next(Path(tmp).glob('cura_*.deb'))
        subprocess.run(['dpkg-deb', '-x', str(deb), str(CACHE)], check=True)
    return CACHE / DEFINITIONS.relative_to('/')


def _settings(stl: Path, layer_height_mm: float, line_width_mm: float,
              speed_mm_s: float | None) -> dict[str, str]:
    """Return the -s settings: layers, widths, 100 % infill, a build volume that fits the part."""
    size = str(_settings_size(trimesh.load(str(stl), force='mesh')))
    settings = {'layer_height': layer_height_mm, 'layer_height_0': layer_height_mm,
                'infill_sparse_density': 100, 'infill_line_distance': line_width_mm,
                'infill_pattern': 'lines', 'top_layers': 0, 'bottom_layers': 999999,
                'adhesion_type': 'none', 'center_object': 'true',
                'machine_width': size, 'machine_depth': size, 'machine_height': size}
    settings.update({key: line_width_mm for key in WIDTH_KEYS})
    if speed_mm_s is not None:
        settings.update({key: speed_mm_s for key in SPEED_KEYS})
        settings['cool_min_layer_time'] = 0
    return {key: str(value) for key, value in settings.items()}


def print_seconds(gcode: Path) -> float:
    """Return CuraEngine's print-time estimate: the last ;TIME_ELAPSED: line of its G-code."""
    found = re.findall(r'^;TIME_ELAPSED:([0-9.eE+-]+)', gcode.read_text(), re.MULTILINE)
    if not found:
        raise RuntimeError(f'{gcode}: no ;TIME_ELAPSED: line, CuraEngine did not finish')
    return float(found[-1])


def slice_stl(stl_path, out_dir, layer_height_mm: float = 0.4, line_width_mm: float = 0.4,
              speed_mm_s: float | None = None) -> CuraResult:
    """Slice stl_path into out_dir/<stem>.gcode; return wall time, print estimate and the file."""
    stl, out = Path(stl_path), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gcode = out / f'{stl.stem}.gcode'
    engine, definitions = _engine(), definitions_dir()
    command = [engine, 'slice', '-j', str(definitions / 'fdmprinter.def.json')]
    for key, value in _settings(stl, layer_height_mm, line_width_mm, speed_mm_s).items():
        command += ['-s', f'{key}={value}']
    command += ['-l', str(stl), '-o', str(gcode)]
    env = dict(os.environ, CURA_ENGINE_SEARCH_PATH=str(definitions))
    start = time.perf_counter()
    done = subprocess.run(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f'CuraEngine failed on {stl}: {done.stderr.strip()[-300:]}')
    return CuraResult(wall_s=wall, print_s=print_seconds(gcode), gcode=gcode)


def gcode_beads(gcode: Path, mesh: trimesh.Trimesh, layer_height_mm: float = 0.4,
                line_width_mm: float = 0.4):
    """Return CuraEngine's depositing moves as beads in the mesh's frame (surface_error.Beads).

    A G0/G1 move deposits when absolute E grows (M82; G92 resets E).  The bead's centre is the
    nozzle Z minus half a layer, its axis vertical.  CuraEngine centres the part in XY and puts
    it on the bed, so the moves are shifted back by the part's XY centre and lowest Z.
    """
    from curved_deposition.geometry.surface_error import Beads
    x = y = z = e = 0.0
    starts, ends = [], []
    for line in gcode.read_text().splitlines():
        if line.startswith('G92'):
            e = float(re.search(r'E([-0-9.]+)', line).group(1)) if 'E' in line else e
            continue
        if not line.startswith(('G0 ', 'G1 ')):
            continue
        values = dict(re.findall(r'([XYZE])([-0-9.]+)', line.split(';')[0]))
        new = (float(values.get('X', x)), float(values.get('Y', y)), float(values.get('Z', z)))
        new_e = float(values.get('E', e))
        if new_e > e + 1e-9 and new[:2] != (x, y):
            starts.append((x, y, z))
            ends.append(new)
        (x, y, z), e = new, new_e
    starts, ends = np.array(starts, dtype=float), np.array(ends, dtype=float)
    size = float(_settings_size(mesh))
    shift = np.array([*(0.5 * (mesh.bounds[0, :2] + mesh.bounds[1, :2]) - size / 2.0),
                      mesh.bounds[0, 2] - 0.5 * layer_height_mm])
    count = len(starts)
    return Beads(starts + shift, ends + shift, np.tile([0.0, 0.0, 1.0], (count, 1)),
                 np.full(count, layer_height_mm), np.full(count, line_width_mm))


def _settings_size(mesh: trimesh.Trimesh) -> float:
    """Return the build plate size that _settings gives CuraEngine for this part, mm."""
    return round(2 * float(max(mesh.extents)) + 20)
