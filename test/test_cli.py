# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The command line contract of issue 2: the plan folder and one-line errors."""

import json
import subprocess
import sys

import numpy as np

from curved_deposition.cli import main
from curved_deposition.geometry import parts
from curved_deposition.outputs.plan_folder import read_toolpath

SUMMARY_KEYS = ('faces', 'part_volume_mm3', 'layers', 'curved_layers', 'flat_layers',
                'path_points', 'path_length_mm', 'spacing_mm', 'layer_height_mm', 'volume_ratio',
                'paper_volume_ratio', 'travel_moves', 'max_step_mm', 'max_tilt_deg',
                'stage_seconds', 'repairs')


def test_plan_writes_the_folder_in_the_files_frame(tmp_path):
    sphere = parts.sphere()
    y_up = sphere.copy()
    y_up.apply_transform(np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]]))
    y_up.export(tmp_path / 'y_up.stl')
    out = tmp_path / 'plan'
    assert main(['plan', str(tmp_path / 'y_up.stl'), '--out', str(out), '--up', 'y',
                 '--layer-height', '0.4', '--spacing', '0.4']) == 0
    header = (out / 'toolpath.csv').read_text().splitlines()[0]
    assert header == 'x,y,z,ax,ay,az,layer,extrude'
    summary = json.loads((out / 'summary.json').read_text())
    assert all(key in summary for key in SUMMARY_KEYS)
    assert summary['travel_moves'] == 0 and summary['up_axis'] == 'y'
    assert (out / 'preview.png').stat().st_size > 10000
    path = read_toolpath(out / 'toolpath.csv')
    # in the file's Y-up frame the part spans y from 0 to 3.2 and the first layer sits low
    assert path.points[:, 1].min() > 0.0 and path.points[:, 1].max() < 3.2
    assert path.points[0, 1] < 0.4 and np.ptp(path.points[:, 2]) > 2.0
    assert np.allclose(np.linalg.norm(path.axes, axis=1), 1.0, atol=1e-5)


def test_bad_input_exits_2_with_one_line_and_no_traceback(tmp_path):
    empty = tmp_path / 'empty.stl'
    empty.write_bytes(b'\0' * 80 + b'\0\0\0\0')
    for part in (tmp_path / 'missing.stl', empty):
        run = subprocess.run([sys.executable, '-m', 'curved_deposition.cli', 'plan', str(part),
                              '--out', str(tmp_path / 'out')], capture_output=True, text=True,
                             timeout=120)
        assert run.returncode == 2
        lines = [line for line in run.stderr.splitlines() if 'error' in line]
        assert len(lines) == 1 and part.name in lines[0], run.stderr
        assert 'Traceback' not in run.stderr


def test_a_partial_config_file_changes_only_its_parameters(tmp_path):
    parts.sphere().export(tmp_path / 'sphere.stl')
    partial = tmp_path / 'partial.yaml'
    partial.write_text('planner:\n  ros__parameters:\n    layer_height_mm: 0.5\n')
    assert main(['plan', str(tmp_path / 'sphere.stl'), '--out', str(tmp_path / 'plan'),
                 '--config', str(partial)]) == 0
    summary = json.loads((tmp_path / 'plan' / 'summary.json').read_text())
    assert summary['layer_height_mm'] == 0.5 and summary['spacing_mm'] == 0.4
    partial.write_text('planner:\n  ros__parameters:\n    layer_hieght_mm: 0.5\n')
    run = subprocess.run([sys.executable, '-m', 'curved_deposition.cli', 'plan',
                          str(tmp_path / 'sphere.stl'), '--config', str(partial), '--out',
                          str(tmp_path / 'bad')], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and 'layer_hieght_mm' in run.stderr
    assert 'Traceback' not in run.stderr
