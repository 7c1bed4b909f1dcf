# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Read back a plan folder as the CLI writes it: toolpath.csv, summary.json, trajectory.csv.

toolpath.csv has the header ``x,y,z,ax,ay,az,layer,extrude`` (mm, part frame, unit nozzle axis,
layer index, extrude 0/1); the trajectory CSV has ``t`` then the joint names (s, rad or m).
"""

from dataclasses import dataclass
import json
from pathlib import Path
from typing import Optional

import numpy as np

from curved_deposition.errors import PlanError
from curved_deposition.path import Toolpath

TOOLPATH_HEADER = 'x,y,z,ax,ay,az,layer,extrude'
TRAJECTORY_FILES = ('trajectory.csv', 'joints.csv')  # the CLI's name, then the ROS node's


@dataclass(frozen=True)
class JointSamples:
    """
    A timed joint trajectory as sampled in the CSV.

    joint_names : joint names
    times : (k,) float, s
    positions : (k, j) float, rad (m for prismatic joints)
    """

    joint_names: tuple
    times: np.ndarray
    positions: np.ndarray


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
    """Read a trajectory CSV (``t`` then joint names) into JointSamples."""
    path = Path(path)
    with open(path, encoding='utf-8') as stream:
        names = stream.readline().strip().split(',')
    if names[0] != 't' or len(names) < 2:
        raise PlanError(f'{path}: header must be t followed by the joint names')
    table = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
    return JointSamples(joint_names=tuple(names[1:]), times=table[:, 0], positions=table[:, 1:])


def read_plan_folder(folder: Path) -> PlanFolder:
    """Read toolpath.csv, summary.json and (when present) the trajectory CSV of a plan folder."""
    folder = Path(folder)
    for name in ('toolpath.csv', 'summary.json'):
        if not (folder / name).is_file():
            raise PlanError(f'{folder} is not a plan folder: {name} is missing')
    summary = json.loads((folder / 'summary.json').read_text(encoding='utf-8'))
    csvs = [folder / name for name in TRAJECTORY_FILES if (folder / name).is_file()]
    return PlanFolder(folder=folder, toolpath=read_toolpath(folder / 'toolpath.csv'),
                      summary=summary, joints=read_joints(csvs[0]) if csvs else None)
