# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Plan report: sections appear only with their data, figures match the plan, plots are drawn."""

import json

from dome_plan import dome_toolpath, write_plan_folder
from matplotlib import image
import pytest

from curved_deposition.errors import PlanError
from curved_deposition.report import write_report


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
