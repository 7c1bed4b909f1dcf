# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Plan report: sections appear only with their data, figures match the plan, plots are drawn."""

import json

from dome_plan import dome_toolpath, write_plan_folder
from matplotlib import image
import numpy as np
import pytest

from curved_deposition.cli import main
from curved_deposition.errors import PlanError
from curved_deposition.geometry import parts
from curved_deposition.outputs.gcode import forward_kinematics, MachineConfig, read_gcode
from curved_deposition.outputs.plan_folder import read_toolpath
from curved_deposition.outputs.report import write_report


@pytest.fixture(scope='module')
def toolpath():
    """Plan a 4-layer spiral on stacked caps."""
    return dome_toolpath()


def _drawn(png):
    """Tell whether a PNG has real content (not one flat colour)."""
    return float(image.imread(png)[..., :3].std()) > 0.02


def test_report_without_robot(toolpath, tmp_path):
    folder = write_plan_folder(tmp_path / 'plan', toolpath)
    text = write_report(folder).read_text()
    assert '## Layers and flattening distortion' in text and '## Material and time' in text
    assert '## Joints' not in text and '## Path deviation' not in text
    assert not (folder / 'report_joints.png').exists()
    assert _drawn(folder / 'report_layers.png')
    volume = toolpath.length_mm * 0.4 * 0.4
    assert f'| deposited bead volume | {volume:.4g} mm³ |' in text
    filament_m = volume / (3.141592653589793 * 0.875 ** 2) / 1000.0
    assert f'| filament length | {filament_m:.4g} m' in text
    assert 'worst 0.016 (layer 3)' in text
    assert f'| path points | {len(toolpath.points)} |' in text


def test_report_with_robot_checks_limits(toolpath, tmp_path):
    folder = write_plan_folder(tmp_path / 'plan', toolpath, trajectory=True)
    text = write_report(folder).read_text()
    assert '## Joints over time' in text and '## Path deviation' in text
    assert 'Within the limits at every sample.' in text
    assert '| nozzle deviation from the path, max | 0.05 mm |' in text
    assert '| robot trajectory duration |' in text
    assert _drawn(folder / 'report_joints.png')
    summary = json.loads((folder / 'summary.json').read_text())
    summary['robot']['joint_limits']['velocity'] = [0.01] * 6
    (folder / 'summary.json').write_text(json.dumps(summary))
    assert 'Limits exceeded: velocity reaches' in write_report(folder).read_text()


def test_report_refuses_a_folder_that_is_not_a_plan(tmp_path):
    with pytest.raises(PlanError, match='toolpath.csv is missing'):
        write_report(tmp_path)


def test_cli_writes_every_output_then_the_report(tmp_path):
    sphere = tmp_path / 'sphere.stl'
    parts.sphere().export(sphere)
    out = tmp_path / 'plan'
    code = main(['plan', str(sphere), '--out', str(out), '--gcode', str(out / 'part.gcode'),
                 '--poses', str(out / 'poses.csv'), '--mcap', str(out / 'recording')])
    assert code == 0
    for name in ('viewer.html', 'poses.csv', 'recording/recording.mcap', 'part.gcode'):
        assert (out / name).is_file(), name
    toolpath = read_toolpath(out / 'toolpath.csv')
    points, _ = forward_kinematics(read_gcode(out / 'part.gcode').xyzac, MachineConfig.load())
    assert np.abs(points - toolpath.points).max() < 0.01
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['gcode']['moves'] == len(toolpath.points) - 1
    assert main(['report', str(out)]) == 0
    assert '5-axis G-code time' in (out / 'report.md').read_text()


def test_cli_report_of_a_non_plan_is_one_line(tmp_path, capsys):
    assert main(['report', str(tmp_path)]) == 2
    error = capsys.readouterr().err.strip()
    assert error.count('\n') == 0 and 'toolpath.csv is missing' in error
