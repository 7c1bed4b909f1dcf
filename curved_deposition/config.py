# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Typed planner configuration from ``config/planner.yaml`` (its one home), named tolerances.

A parameter file given by the user is merged over these defaults, as ROS parameter files are.
"""

from dataclasses import dataclass, fields, replace
from pathlib import Path
import sys
from typing import Any, Optional

import yaml

from curved_deposition.errors import PlanError

PACKAGE = 'curved_deposition'


def config_dir() -> Path:
    """Return the folder holding the YAML configs: the source tree's, else the installed share."""
    source = Path(__file__).resolve().parents[1] / 'config'
    if (source / 'planner.yaml').is_file():
        return source
    installed = Path(sys.prefix) / 'share' / PACKAGE / 'config'
    if (installed / 'planner.yaml').is_file():
        return installed
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE)) / 'config'
    except Exception as exc:  # ament index absent or package not registered
        raise FileNotFoundError(f'cannot find {PACKAGE} config/planner.yaml') from exc


def read_ros_parameters(path: Path, node: str) -> dict:
    """Read the ``node: ros__parameters:`` mapping of a ROS 2 parameter YAML file."""
    with open(path, encoding='utf-8') as stream:
        data = yaml.safe_load(stream) or {}
    return dict(data.get(node, {}).get('ros__parameters', {}))


def load_section(cls: type, file_name: str, node: str, path: Optional[Path] = None) -> Any:
    """
    Build a config dataclass from its YAML section: package defaults merged with ``path``.

    As with ROS parameter files, a partial file changes only the parameters it names; a name
    the dataclass does not have is refused.
    """
    values = read_ros_parameters(config_dir() / file_name, node)
    if path is not None:
        given = read_ros_parameters(Path(path), node)
        unknown = set(given) - {f.name for f in fields(cls)}
        if unknown:
            raise PlanError(f'{path}: unknown {node} parameters {sorted(unknown)}')
        values.update(given)
    missing = {f.name for f in fields(cls)} - values.keys()
    if missing:
        raise PlanError(f'{file_name} lacks parameters: {sorted(missing)}')
    return cls(**{f.name: typed_value(f.type, values[f.name]) for f in fields(cls)})


def typed_value(kind: Any, value: Any) -> Any:
    """Coerce a YAML value to a dataclass field type (tuples stay flat, bool strict)."""
    name = kind if isinstance(kind, str) else kind.__name__
    if name == 'tuple':
        return tuple(value)
    if name == 'bool':
        if not isinstance(value, bool):
            raise PlanError(f'expected true or false, got {value!r}')
        return value
    return {'int': int, 'float': float, 'str': str}[name](value)


def with_fields(config: Any, what: str, **overrides: Any) -> Any:
    """Return a copy of a config dataclass with fields replaced (None ignored), type-checked."""
    chosen = {k: v for k, v in overrides.items() if v is not None}
    kinds = {f.name: f.type for f in fields(config)}
    unknown = set(chosen) - set(kinds)
    if unknown:
        raise PlanError(f'unknown {what}: {sorted(unknown)}')
    return replace(config, **{k: typed_value(kinds[k], v) for k, v in chosen.items()})


@dataclass(frozen=True)
class PlannerConfig:
    """Every planner parameter; values come from ``config/planner.yaml``, never from code."""

    up_axis: str
    max_faces: int
    max_file_mb: float
    hole_fill_max_edges: int
    layer_height_mm: float
    layer_method: str
    upward_normal_z: float
    horizontal_normal_z: float
    area_tolerance_mm2: float
    grid_cells_max: int
    skin_layers: int
    flatten_method: str
    landmarks: int
    isomap_max_vertices: int
    nozzle_diameter_mm: float
    spacing_mm: float
    fill_percent: float
    ring_method: str
    max_tilt_deg: float
    axis_tolerance_deg: float
    axis_smoothing_mm: float
    axis_method: str
    nozzle_cone_deg: float
    nozzle_length_mm: float
    holder_radius_mm: float
    travel_lift_mm: float
    top_surface_samples: int
    collision_tip_mm: float
    workers: int
    workers_min_path_m: float
    mode: str
    walls: int
    min_layer_height_mm: float
    max_layer_height_mm: float
    start_boundary: str
    mid_surface_max_thickness_mm: float
    fragment_max_share: float

    @classmethod
    def load(cls, path: Optional[Path] = None, **overrides: Any) -> 'PlannerConfig':
        """Build the config from the YAML file (default: the package's), then apply overrides."""
        return load_section(cls, 'planner.yaml', 'planner', path).with_overrides(**overrides)

    def with_overrides(self, **overrides: Any) -> 'PlannerConfig':
        """Return a copy with the given fields replaced (None values are ignored), type-checked."""
        return with_fields(self, 'planner parameters', **overrides)

    @property
    def path_spacing_mm(self) -> float:
        """Ring spacing after the fill percentage: lower fill widens the spacing."""
        return self.spacing_mm / (self.fill_percent / 100.0)


@dataclass(frozen=True)
class Tolerances:
    """Named geometric tolerances (mm unless stated) used across the core."""

    merge_digits: int = 6           # vertex merge precision when repairing meshes (1e-6 mm)
    snap_fraction: float = 0.05     # clip: |field| under this fraction of the mean edge snaps to 0
    clean_polygon_mm: float = 1e-3  # pyclipper CleanPolygons distance for offset rings
    clipper_scale: float = 1e5      # integer scale for pyclipper (10 nm resolution)
    barycentric_eps: float = 1e-9   # point-in-triangle slack for flat -> 3D point location
    volume_ratio_limit: float = 0.25  # refuse a plan depositing more than 25 % off the volume


TOL = Tolerances()
