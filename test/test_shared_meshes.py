# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Every mesh in ../shared/meshes loads and plans, or is refused with a one-line PlanError.

The folder and its MANIFEST.tsv (sources, licences, measured properties) live outside the
repository; without them this module is skipped. Each file is planned in a child process with a
time-out, so a hang or a crash fails its own test instead of the session.
"""

import csv
import json
from pathlib import Path
import subprocess
import sys
import warnings

import pytest

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import MeshError
from curved_deposition.geometry.mesh import load_part

SHARED = Path(__file__).resolve().parents[2] / 'shared' / 'meshes'
MANIFEST = SHARED / 'MANIFEST.tsv'
CONFIG = PlannerConfig.load()

pytestmark = pytest.mark.skipif(not MANIFEST.is_file(),
                                reason=f'shared test meshes not present at {SHARED}')


def manifest() -> dict:
    """Return the MANIFEST.tsv rows by file name ({} when the folder is absent)."""
    if not MANIFEST.is_file():
        return {}
    with open(MANIFEST, encoding='utf-8', newline='') as stream:
        lines = [line for line in stream if not line.startswith('#')]
    return {row['file']: row for row in csv.DictReader(lines, delimiter='\t')}


def shared_meshes() -> list:
    """Return the paths of the meshes listed in MANIFEST.tsv, sorted by name."""
    return [SHARED / name for name in sorted(manifest())]


def is_clean(row: dict) -> bool:
    """Tell whether the manifest measured the file as one closed, outward-wound body."""
    return (row['watertight'] == 'True' and row['winding_consistent'] == 'True'
            and row['degenerate_faces'] == '0' and row['bodies'] == '1'
            and row['volume_mm3'] not in ('NA', '') and float(row['volume_mm3']) > 0)


@pytest.mark.parametrize('path', shared_meshes(), ids=lambda path: path.name)
def test_shared_mesh_loads_or_is_refused_with_a_reason(path):
    row = manifest()[path.name]
    try:
        part = load_part(path, CONFIG)
    except MeshError as exc:
        message = str(exc)
        assert message.startswith(f'{path.name}: ') and '\n' not in message
        assert not is_clean(row), f'a clean mesh was refused: {message}'
        return
    mesh = part.mesh
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    if is_clean(row):
        # the manifest rounds volumes to 0.001 mm^3
        assert mesh.volume == pytest.approx(float(row['volume_mm3']), rel=1e-6, abs=6e-4)
    else:
        assert part.repairs, 'a broken mesh loaded without any reported repair'


def test_y_up_pawn_stands_upright():
    path = SHARED / 'c_bench_0010k_staunton_pawn.stl'
    if not path.is_file():
        pytest.skip(f'{path.name} not in {SHARED}')
    z_up = load_part(path, CONFIG).mesh
    y_up = load_part(path, CONFIG.with_overrides(up_axis='y')).mesh
    assert z_up.extents[1] == pytest.approx(43.0, abs=0.01)  # modelled tall along +Y
    assert y_up.extents[2] == pytest.approx(43.0, abs=0.01)
    assert y_up.volume == pytest.approx(z_up.volume)


# A planning run of one file in a fresh interpreter; prints one JSON line with the outcome.
PLAN_CHILD = """
import json, sys, time, traceback
import numpy as np
from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanError
from curved_deposition.pipeline import plan_file
start = time.perf_counter()
try:
    plan = plan_file(sys.argv[1], PlannerConfig.load(**json.loads(sys.argv[2])))
except PlanError as exc:
    result = {'outcome': 'refused', 'type': type(exc).__name__, 'message': str(exc)}
except Exception as exc:
    result = {'outcome': 'crashed', 'type': type(exc).__name__, 'message': str(exc),
              'traceback': traceback.format_exc()}
else:
    path = plan.toolpath
    result = {'outcome': 'planned', 'travel_moves': plan.summary['travel_moves'],
              'path_points': len(path.points), 'repairs': plan.summary['repairs'],
              'finite': bool(np.isfinite(path.points).all() and np.isfinite(path.axes).all())}
result['seconds'] = round(time.perf_counter() - start, 1)
print(json.dumps(result))
"""
PLAN_TIMEOUT_S = 240
# Parts too large to plan at the default 0.4 mm within the time-out get coarser layers and rings:
# the 196 x 70 x 198 mm distorted_a at 0.4 mm ran past 400 s, at 0.8 mm past 350 s (measured on
# 2 loaded cores); at 2 mm it takes 35-40 s. The 94k-face ball ends in 10-20 s at the defaults.
COARSE = {'c_bench_0001k_distorted_a.obj': {'layer_height_mm': 2.0, 'spacing_mm': 2.0}}


def plan_in_subprocess(path: Path, overrides: dict) -> dict:
    """Plan one file with ``plan_file`` in a child process; fail the test if it runs too long."""
    command = [sys.executable, '-c', PLAN_CHILD, str(path), json.dumps(overrides)]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=PLAN_TIMEOUT_S,
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:  # subprocess.run has killed the child
        pytest.fail(f'{path.name}: planning did not end within {PLAN_TIMEOUT_S} s (killed)')
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines:
        pytest.fail(f'{path.name}: the planning process exited with {done.returncode}\n'
                    + done.stderr[-3000:])
    return json.loads(lines[-1])


@pytest.mark.parametrize('path', shared_meshes(), ids=lambda path: path.name)
def test_shared_mesh_plans_or_is_refused_with_a_plan_error(path):
    overrides = COARSE.get(path.name, {})
    config = PlannerConfig.load(**overrides)
    try:
        loaded = load_part(path, config)
    except MeshError as exc:
        loaded, refusal = None, str(exc)
    result = plan_in_subprocess(path, overrides)
    assert result['outcome'] != 'crashed', (
        f'{path.name}: {result["type"]}: {result["message"]}\n{result["traceback"]}')
    if result['outcome'] == 'refused':
        message = result['message']
        assert message and '\n' not in message, repr(message)
        assert path.name in message or len(message.split()) >= 6, f'vague refusal: {message!r}'
        if loaded is None:
            assert (result['type'], message) == ('MeshError', refusal)
        return
    assert loaded is not None, f'planned a file the loader refuses: {refusal}'
    assert result['finite'] and result['path_points'] > 0
    assert result['repairs'] == loaded.repairs  # every repair of the loader reaches the summary
    if result['travel_moves']:  # a gap in the one continuous path is reported, not failed
        warnings.warn(f'{path.name}: {result["travel_moves"]} travel moves in the planned path '
                      f'(overrides {overrides or "none"})')
