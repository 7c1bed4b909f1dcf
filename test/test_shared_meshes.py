# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Every mesh in ../shared/meshes loads (repairs reported) or is refused with a MeshError.

The folder and its MANIFEST.tsv (sources, licences, measured properties) live outside the
repository; without them this module is skipped.
"""

import csv
from pathlib import Path

import pytest

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import MeshError
from curved_deposition.mesh import load_part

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
