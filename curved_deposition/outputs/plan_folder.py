# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
The plan folder: toolpath.csv, summary.json and trajectory.csv, written and read back.

toolpath.csv has the header ``x,y,z,ax,ay,az,layer,extrude`` (mm, part frame, unit nozzle axis,
layer index, extrude 0/1); the trajectory CSV has ``t``, the joint names and ``bead_mm`` (s, rad
or m, mm of bead laid so far). summary.json's ``output_seconds`` holds each writer's wall time.
"""

from dataclasses import dataclass
import json
from pathlib import Path
import time
from typing import Optional

import numpy as np

from curved_deposition.errors import PlanError
from curved_deposition.geometry.mesh import up_rotation
from curved_deposition.geometry.path import Toolpath
from curved_deposition.outputs.csv_table import write_csv
from curved_deposition.outputs.preview import write_preview

TOOLPATH_HEADER = 'x,y,z,ax,ay,az,layer,extrude'
TRAJECTORY_FILE = 'trajectory.csv'
BEAD_COLUMN = 'bead_mm'            # the trajectory's last column: bead laid so far, mm


@dataclass(frozen=True)
class JointSamples:
    """
    A timed joint trajectory as sampled in the CSV.

    joint_names : joint names
    times : (k,) float, s
    positions : (k, j) float, rad (m for prismatic joints)
    bead_mm : (k,) float, bead laid so far, mm (the last column, ``bead_mm``), or None
    """

    joint_names: tuple
    times: np.ndarray
    positions: np.ndarray
    bead_mm: Optional[np.ndarray] = None


@dataclass(frozen=True)
class PlanFolder:
    """What a plan folder holds; ``joints`` is None without a trajectory CSV."""

    folder: Path
    toolpath: Toolpath
    summary: dict
    joints: Optional[JointSamples]


def read_toolpath(path: Path) -> Toolpath:
    """Read toolpath.csv into a Toolpath, refusing a file with another header."""
    path = Path(path)
    with open(path, encoding='utf-8') as stream:
        header = stream.readline().strip()
    if header != TOOLPATH_HEADER:
        raise PlanError(f'{path}: header must be {TOOLPATH_HEADER!r}, found {header!r}')
    table = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
    return Toolpath(points=table[:, 0:3], axes=table[:, 3:6], layer=table[:, 6].astype(int),
                    extrude=table[:, 7].astype(bool))


def read_joints(path: Path) -> JointSamples:
    """Read a trajectory CSV (``t``, the joint names, maybe ``bead_mm``) into JointSamples."""
    path = Path(path)
    with open(path, encoding='utf-8') as stream:
        names = stream.readline().strip().split(',')
    if names[0] != 't' or len(names) < 2:
        raise PlanError(f'{path}: header must be t followed by the joint names')
    table = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
    if names[-1] == BEAD_COLUMN:
        return JointSamples(joint_names=tuple(names[1:-1]), times=table[:, 0],
                            positions=table[:, 1:-1], bead_mm=table[:, -1])
    return JointSamples(joint_names=tuple(names[1:]), times=table[:, 0], positions=table[:, 1:])


def read_plan_folder(folder: Path) -> PlanFolder:
    """Read toolpath.csv, summary.json and (when present) the trajectory CSV of a plan folder."""
    folder = Path(folder)
    for name in ('toolpath.csv', 'summary.json'):
        if not (folder / name).is_file():
            raise PlanError(f'{folder} is not a plan folder: {name} is missing')
    summary = json.loads((folder / 'summary.json').read_text(encoding='utf-8'))
    trajectory = folder / TRAJECTORY_FILE
    return PlanFolder(folder=folder, toolpath=read_toolpath(folder / 'toolpath.csv'),
                      summary=summary,
                      joints=read_joints(trajectory) if trajectory.is_file() else None)


def write_plan_folder(plan, folder: Path, up_axis: str, joints=None, preview: bool = True,
                      title: str = '') -> dict:
    """Write toolpath.csv (in the part file's own frame), trajectory.csv and preview.png.

    Returns the summary to write as summary.json once the caller has added its own entries.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    summary = dict(plan.summary, up_axis=up_axis)
    # toolpath.csv is in the part file's own frame: undo the up-axis turn of a Y-up part
    timed_output(summary, 'toolpath_csv', write_toolpath_csv,
                 plan.toolpath.rotated(up_rotation(up_axis).T), folder / 'toolpath.csv')
    if joints is not None:
        timed_output(summary, 'trajectory_csv', write_trajectory_csv, joints,
                     folder / TRAJECTORY_FILE)
        summary['robot'] = joints.summary()
    if preview:
        timed_output(summary, 'preview', write_preview, plan.toolpath, folder / 'preview.png',
                     title=title, sub_volumes=plan.summary.get('sub_volumes'))
    return summary


def timed_output(summary: dict, name: str, write, *args, **kwargs):
    """Call the writer ``write``; its wall seconds go to ``summary['output_seconds'][name]``."""
    start = time.perf_counter()
    try:
        return write(*args, **kwargs)
    finally:
        summary.setdefault('output_seconds', {})[name] = round(time.perf_counter() - start, 4)


def write_toolpath_csv(toolpath: Toolpath, path: Path) -> Path:
    """Write rows in execution order: mm in the part frame, unit axis, layer, extrude 0/1."""
    return write_csv(path, TOOLPATH_HEADER, [*toolpath.points.T, *toolpath.axes.T,
                                             toolpath.layer, toolpath.extrude.astype(int)],
                     [6] * 6 + [None, None])


def write_trajectory_csv(joints, path: Path) -> Path:
    """Write a JointPlan's trajectory.csv: ``t``, the joint names, ``bead_mm``; s, rad or m, mm."""
    header = ','.join(('t',) + tuple(joints.joint_names) + (BEAD_COLUMN,))
    return write_csv(path, header, [joints.times, *joints.positions.T, joints.bead_mm],
                     [6] + [9] * len(joints.joint_names) + [6])


def summary_json(summary: dict, indent: Optional[int] = None) -> str:
    """Return the summary as JSON text, numpy scalars and arrays turned into plain values."""
    return json.dumps(summary, default=_json_default, indent=indent, sort_keys=True)


def _json_default(value):
    """Turn a numpy value into a plain JSON value (json.dumps calls this for unknown types)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f'not JSON serialisable: {type(value).__name__}')


def write_summary(summary: dict, path: Path) -> Path:
    """Write summary.json (indented, numpy values converted)."""
    Path(path).write_text(summary_json(summary, indent=2) + '\n', encoding='utf-8')
    return Path(path)
