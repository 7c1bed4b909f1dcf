# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The planner: mesh -> layers -> pieces (flattened for offset rings) -> fill -> one path.

Each stage lives in its own module; this one only sequences them, times them and reports.
"""

from collections import defaultdict
from dataclasses import dataclass, field
import logging
import math
from pathlib import Path
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import trimesh

from curved_deposition import parallel
from curved_deposition.clock import StageClock
from curved_deposition.config import PlannerConfig, TOL
from curved_deposition.errors import PlanError
from curved_deposition.geometry.axis import axis_deviation_summary
from curved_deposition.geometry.connect import BRIDGE
from curved_deposition.geometry.decompose import decompose
from curved_deposition.geometry.layers import Layer, Share
from curved_deposition.geometry.mesh import load_part, validate_mesh
from curved_deposition.geometry.path import (
    fill_layer, fill_layers, FillJob, fitted_rings, join_layers, LayerPath, showing_layers,
    Toolpath)
from curved_deposition.geometry.pieces import layer_pieces
from curved_deposition.geometry.shell import plan_shell, ShellPath
from curved_deposition.geometry.surface_error import (layer_bead_sizes, toolpath_beads,
                                                      top_surface_error)

LOG = logging.getLogger(__name__)
Progress = Callable[[str, float], None]
MODES = ('solid', 'shell')
PRELOAD = ('curved_deposition.pipeline',)  # what a helper imports before taking layers


@dataclass
class Plan:
    """A planned part: the continuous toolpath, its layers and the summary.json content."""

    toolpath: Toolpath
    layers: List[Layer]
    summary: dict
    part: trimesh.Trimesh
    layer_stats: List[dict] = field(default_factory=list)


def plan_file(path, config: PlannerConfig, progress: Optional[Progress] = None) -> Plan:
    """Load, validate and repair a part file, then plan it."""
    clock = StageClock()
    loaded = clock.run('load', load_part, Path(path), config)
    return plan_mesh(loaded.mesh, config, progress, repairs=loaded.repairs, clock=clock)


def plan_mesh(mesh: trimesh.Trimesh, config: PlannerConfig,
              progress: Optional[Progress] = None, repairs: Sequence[str] = (),
              clock: Optional[StageClock] = None) -> Plan:
    """Plan one continuous path for a part mesh in mm: curved layers, or a wall in shell mode.

    When the curved layers do not fit the part (the path would deposit more than
    ``volume_ratio_limit`` off its volume), the part is planned once more with flat layers
    only, and the summary says so under ``fallback``; if those do not fit either, it is
    refused with both figures.
    """
    clock = clock or StageClock()
    notify = progress or (lambda stage, fraction: None)
    if config.mode not in MODES:
        raise PlanError(f"mode must be one of {', '.join(MODES)}, not {config.mode!r}")
    if 'load' not in clock.seconds:
        mesh, more = clock.run('load', validate_mesh, mesh, config, 'part')
        repairs = list(repairs) + list(more)
    if config.mode == 'shell':
        notify('shell', 0.0)
        shell = clock.run('shell', plan_shell, mesh, config)
        notify('shell', 1.0)
        summary = summarise_shell(mesh, config, shell, clock, repairs)
        return Plan(toolpath=shell.toolpath, layers=[], summary=summary, part=mesh)
    try:
        return _plan(mesh, config, progress, repairs, clock)
    except _DoesNotFit as exc:
        if config.layer_method == 'flat':
            raise PlanError(str(exc)) from None
        LOG.info('%s; planning with flat layers instead', exc)
        try:
            plan = _plan(mesh, config.with_overrides(layer_method='flat'), progress, repairs,
                         clock)
        except _DoesNotFit as flat:
            raise PlanError(f'{exc}; with flat layers too: {flat}') from None
        plan.summary['fallback'] = f'flat layers: {exc}'
        return plan


class _DoesNotFit(PlanError):
    """The planned path would deposit too much more or less than the part's volume."""


def _plan(mesh: trimesh.Trimesh, config: PlannerConfig, progress: Optional[Progress],
          repairs: Sequence[str], clock: StageClock) -> Plan:
    """Plan a validated part with the configured layer method (see ``plan_mesh``)."""
    notify = progress or (lambda stage, fraction: None)
    notify('layers', 0.0)
    with parallel.Pool(layer_workers(mesh, config), PRELOAD) as pool:
        share = Share(lambda fn, jobs: pool.run(fn, jobs, lambda _: None), pool.width)
        layers, volumes, layer_info = clock.run('layers', decompose, mesh, config, notify, share)
        skins = showing_layers(layers, mesh, config)
        stats, candidates, sizes = all_rings(layers, config, clock, notify, pool, skins)
        paths = fill_layers(layers, candidates, sizes, config, clock, notify,
                            LayerFill(pool, layers, config, clock, skins), ahead=pool.shared)
    if not paths:
        raise PlanError('no layer is wide enough for one bead: the part is smaller than the '
                        f'nozzle ({config.path_spacing_mm} mm spacing)')
    notify('path', 0.0)
    toolpath, hops = clock.run('path', join_layers, paths, config)
    notify('path', 1.0)
    top = clock.run('top_surface', measure_top_surface, mesh, config, layers, toolpath)
    summary = summarise(mesh, config, layers, toolpath, stats, layer_info, clock, repairs)
    summary['top_surface'] = top
    summary['max_layer_hop_mm'] = max(hops, default=0.0)
    summary['sub_volumes'] = volumes
    summary['clearance_conflicts'] = layer_info.get('clearance_conflicts', 0)
    summary['max_bridge_mm'] = max([p.bridge_mm for p in paths] + [
        hop for hop in hops if hop <= BRIDGE * config.path_spacing_mm], default=0.0)
    if abs(summary['volume_ratio'] - 1.0) > TOL.volume_ratio_limit:
        raise _DoesNotFit(f"the planned path would deposit {summary['volume_ratio']:.2f} x the "
                          f'part volume with {config.layer_method} layers')
    return Plan(toolpath=toolpath, layers=layers, summary=summary, part=mesh, layer_stats=stats)


def measure_top_surface(mesh: trimesh.Trimesh, config: PlannerConfig, layers: List[Layer],
                        toolpath: Toolpath) -> dict:
    """Return the top-surface error of the plan's beads (geometry/surface_error.py), or {}."""
    if config.top_surface_samples <= 0:
        return {}
    heights, widths = layer_bead_sizes(toolpath, layers, config.path_spacing_mm,
                                       config.layer_height_mm)
    return top_surface_error(mesh, toolpath_beads(toolpath, heights, widths),
                             config.max_tilt_deg, config.top_surface_samples)


def layer_workers(mesh: trimesh.Trimesh, config: PlannerConfig) -> int:
    """Return the processes for the per-layer work: ``workers``, 1 for a part too small."""
    path_m = mesh.volume / (config.path_spacing_mm * config.layer_height_mm) / 1000.0
    return parallel.worker_count(config.workers) if path_m >= config.workers_min_path_m else 1


def all_rings(layers: List[Layer], config: PlannerConfig, clock: StageClock, notify: Progress,
              pool: parallel.Pool, skins: List[bool]
              ) -> Tuple[List[dict], List[np.ndarray], List[np.ndarray]]:
    """Every layer's stats, ring samples (where its walk may start) and their counts per ring.

    Layers are independent once built, so the pool's processes share them; each keeps the
    pieces and rings it made for the layer's fill (``LayerFill``), so they never travel back,
    and the plan is the same bit for bit with any number of processes.  The wall time is
    charged to the stages in proportion to the time the layers spent in each.
    """
    start = time.perf_counter()
    jobs = [(pool.token, i, layer, config, skins[i]) for i, layer in enumerate(layers)]
    done = pool.run(layer_work, jobs, lambda fraction: notify('flatten', fraction))
    _charge(clock, [d[2] for d in done], time.perf_counter() - start)
    return [d[0] for d in done], [d[1] for d in done], [d[3] for d in done]


def layer_work(job: Tuple[str, int, Layer, PlannerConfig, bool]
               ) -> Tuple[dict, np.ndarray, Dict[str, float], np.ndarray]:
    """One layer's stats, ring samples, seconds per stage and samples per ring.

    Its pieces and rings are kept in this process for its fill (``fill_work``).
    """
    token, key, layer, config, skin = job
    clock = StageClock()
    start = time.perf_counter()
    pieces, info = layer_pieces(layer, config, clock)
    rings = [clock.run('fill', fitted_rings, piece, layer, config, skin) for piece in pieces]
    clock.seconds['fill'] += time.perf_counter() - start - sum(clock.seconds.values())
    parallel.keep(token, key, (pieces, rings))
    points = np.concatenate([r.points for r in rings] or [np.zeros((0, 3))])
    sizes = np.concatenate([r.sizes for r in rings] or [np.zeros(0, dtype=np.int64)])
    return info, points, dict(clock.seconds), sizes


class LayerFill:
    """Fills layers (``fill_layers``' jobs) in the processes that made their rings."""

    def __init__(self, pool: parallel.Pool, layers: List[Layer], config: PlannerConfig,
                 clock: StageClock, skins: List[bool]) -> None:
        """Fill ``layers`` with ``pool``, whose last run made their rings; time goes to clock."""
        self.pool, self.layers, self.config, self.clock = pool, layers, config, clock
        self.skins = skins

    def __call__(self, jobs: List[FillJob], progress: Callable[[float], None]
                 ) -> List[Optional[LayerPath]]:
        """Return each job's layer path (None for a layer without rings)."""
        start = time.perf_counter()
        done = self.pool.run_where(fill_work, [
            (i, (self.pool.token, i, self.layers[i], self.config, self.skins[i], *rest))
            for i, *rest in jobs],
            progress)
        _charge(self.clock, [d[1] for d in done], time.perf_counter() - start)
        return [d[0] for d in done]


def fill_work(job: tuple) -> Tuple[Optional[LayerPath], Dict[str, float]]:
    """Fill one layer from the pieces and rings kept here (made again where a helper died)."""
    token, key, layer, config, _, start, arrive, leave = job
    if parallel.kept(token, key) is None:
        layer_work(job[:5])
    pieces, rings = parallel.kept(token, key)
    clock = StageClock()
    path = fill_layer(pieces, rings, layer.index, config, start, clock, arrive, leave)
    return path, dict(clock.seconds)


def _charge(clock: StageClock, spent: List[Dict[str, float]], wall: float) -> None:
    """Charge ``wall`` seconds to the stages in proportion to the jobs' ``spent`` seconds."""
    total: Dict[str, float] = defaultdict(float)
    for seconds in spent:
        for stage, value in seconds.items():
            total[stage] += value
    clock.charge(total, wall)


def summarise(mesh: trimesh.Trimesh, config: PlannerConfig, layers: List[Layer],
              toolpath: Toolpath, stats: List[dict], layer_info: dict, clock: StageClock,
              repairs: Sequence[str]) -> dict:
    """Build the summary.json content: sizes, the volume check, path quality and stage timings."""
    volume = float(mesh.volume)
    length = toolpath.length_mm
    spacing, height = config.path_spacing_mm, config.layer_height_mm
    bead = math.pi * (config.nozzle_diameter_mm / 2.0) ** 2
    tilt = np.degrees(np.arccos(np.clip(toolpath.axes[:, 2], -1.0, 1.0)))
    curved = [s for s in stats if s['kind'] == 'curved']
    flattened = [s for s in curved if 'eq2_mean' in s]
    return {
        'mode': 'solid',
        'faces': int(len(mesh.faces)),
        'part_volume_mm3': volume,
        'bbox_mm': (mesh.bounds[1] - mesh.bounds[0]).tolist(),
        'layers': len(layers),
        'curved_layers': sum(1 for layer in layers if layer.kind == 'curved'),
        'flat_layers': sum(1 for layer in layers if layer.kind == 'flat'),
        'split_height_mm': layer_info.get('split_height_mm'),
        'graded_skin': bool(layer_info.get('graded_skin')),
        'layer_method': config.layer_method,
        'flatten_method': config.flatten_method,
        'path_points': int(len(toolpath.points)),
        'path_length_mm': length,
        'spacing_mm': spacing,
        'layer_height_mm': height,
        'nozzle_diameter_mm': config.nozzle_diameter_mm,
        'volume_ratio': length * spacing * height / volume,
        'paper_volume_ratio': length * bead / volume,
        'travel_moves': toolpath.travel_moves,
        'travel_length_mm': toolpath.travel_length_mm,
        'max_step_mm': float(toolpath.steps.max()) if len(toolpath.points) > 1 else 0.0,
        'max_tilt_deg': float(tilt.max()),
        **axis_deviation_summary(toolpath.axes, toolpath.layer_normals),
        'eq2_mean_per_face': (float(np.mean([s['eq2_mean'] for s in flattened]))
                              if flattened else None),
        'unfilled_area_mm2': float(sum(s.get('unfilled_area_mm2', 0.0) for s in curved)),
        'stage_seconds': {k: round(v, 4) for k, v in clock.seconds.items()},
        'stage_peak_rss_mib': {k: round(v, 1) for k, v in clock.peak_mib.items()},
        'repairs': list(repairs),
        'layer_stats': stats,
    }


def summarise_shell(mesh: trimesh.Trimesh, config: PlannerConfig, shell: ShellPath,
                    clock: StageClock, repairs: Sequence[str]) -> dict:
    """Build summary.json for a wall: sizes, bead heights laid, path quality, stage timings.

    ``area_ratio`` is deposited length x mean bead height / (walls x surface area), about 1
    when the wall covers the surface once.
    """
    toolpath, beads = shell.toolpath, shell.bead_heights
    tilt = np.degrees(np.arccos(np.clip(toolpath.axes[:, 2], -1.0, 1.0)))
    mean_bead = float(beads.mean()) if len(beads) else config.layer_height_mm
    area = float(shell.surface.area)
    return {
        'mode': 'shell',
        'faces': int(len(mesh.faces)),
        'surface_area_mm2': area,
        'bbox_mm': (mesh.bounds[1] - mesh.bounds[0]).tolist(),
        **shell.info,
        'walls': config.walls,
        'path_points': int(len(toolpath.points)),
        'path_length_mm': toolpath.length_mm,
        'spacing_mm': config.path_spacing_mm,
        'layer_height_mm': config.layer_height_mm,
        'min_layer_height_mm': config.min_layer_height_mm,
        'max_layer_height_mm': config.max_layer_height_mm,
        'bead_height_mm': ({'min': float(beads.min()), 'max': float(beads.max()),
                            'p5': float(np.percentile(beads, 5)),
                            'p95': float(np.percentile(beads, 95)), 'mean': mean_bead,
                            'samples': int(len(beads))} if len(beads) else {'samples': 0}),
        'area_ratio': toolpath.length_mm * mean_bead / (config.walls * area),
        'travel_moves': toolpath.travel_moves,
        'travel_length_mm': toolpath.travel_length_mm,
        'max_step_mm': float(toolpath.steps[toolpath.extrude[1:]].max(initial=0.0)),
        'max_tilt_deg': float(tilt.max()),
        **axis_deviation_summary(toolpath.axes, toolpath.layer_normals),
        'stage_seconds': {k: round(v, 4) for k, v in clock.seconds.items()},
        'stage_peak_rss_mib': {k: round(v, 1) for k, v in clock.peak_mib.items()},
        'repairs': list(repairs),
    }
