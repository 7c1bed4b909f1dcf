# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""HTML viewer: self-contained, renders in headless Chromium with no console errors, rotates."""

from pathlib import Path
import re
import shutil
import subprocess

from dome_plan import dome_mesh, dome_toolpath
from matplotlib import image
import numpy as np
import pytest
import trimesh

from curved_deposition.outputs.viewer import decimate_mesh, decimate_path, write_viewer

CHROMIUM = shutil.which('chromium')
FLAGS = ('--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
         '--disable-background-networking', '--disable-component-update', '--disable-sync',
         '--enable-logging=stderr', '--v=0', '--window-size=800,600')
DRAG = """<script>
const c = document.getElementById('view');
c.dispatchEvent(new PointerEvent('pointerdown', {clientX: 100, clientY: 100, bubbles: true}));
window.dispatchEvent(new PointerEvent('pointermove', {clientX: 180, clientY: 130, bubbles: true}));
window.dispatchEvent(new PointerEvent('pointerup', {bubbles: true}));
</script></body>"""

needs_chromium = pytest.mark.skipif(CHROMIUM is None,
                                    reason='chromium not installed: run `make browser`')


def _chromium(page: Path, tmp_path: Path, *mode: str) -> tuple:
    """Run headless Chromium on a file with a fresh profile; return (stdout, console lines)."""
    profile = tmp_path / f'profile_{len(list(tmp_path.glob("profile_*")))}'
    result = subprocess.run([CHROMIUM, *FLAGS, f'--user-data-dir={profile}', *mode,
                             page.as_uri()], capture_output=True, text=True, timeout=60)
    console = [line for line in result.stderr.splitlines() if ':CONSOLE' in line]
    return result.stdout, console


def _body(dom: str) -> dict:
    """Return the data-* attributes of the dumped <body>."""
    tag = re.search(r'<body([^>]*)>', dom).group(1)
    return dict(re.findall(r'data-([a-z]+)="([^"]*)"', tag))


@pytest.fixture(scope='module')
def page(tmp_path_factory):
    """Write the viewer of the dome part and its 4-layer path."""
    return write_viewer(dome_mesh(), dome_toolpath(), tmp_path_factory.mktemp('v') / 'plan.html',
                        title='dome')


def test_page_is_self_contained_and_small(page):
    text = page.read_text()
    assert not re.search(r'(src|href)\s*=|https?://|@import|fetch\(|XMLHttpRequest', text)
    assert page.stat().st_size < 250_000


def test_decimation_keeps_the_budget_and_layer_ends():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=20.0)
    vertices, faces = decimate_mesh(sphere, 2000)
    assert 500 < len(faces) <= 2000 and faces.max() < len(vertices)
    assert np.abs(np.linalg.norm(vertices, axis=1) - 20.0).max() < 1.0
    toolpath = dome_toolpath()
    rows = decimate_path(toolpath, 1000)
    assert len(rows) <= 1000 + 2 * 4
    ends = np.flatnonzero(np.diff(toolpath.layer))
    assert set(ends) | set(ends + 1) | {0, len(toolpath.points) - 1} <= set(rows)


@needs_chromium
def test_renders_without_console_errors(page, tmp_path):
    dom, console = _chromium(page, tmp_path, '--dump-dom')
    assert console == []
    body = _body(dom)
    assert body['status'] == 'rendered' and body['strokes'] == '4'
    _, console = _chromium(page, tmp_path, f'--screenshot={tmp_path / "shot.png"}')
    assert console == []
    pixels = image.imread(tmp_path / 'shot.png')[..., :3]
    ink = (pixels < 0.95).any(axis=2).mean()
    assert ink > 0.1, 'the part and path cover part of the screen'
    blue = (pixels[..., 2] > 0.8) & (pixels[..., 0] < 0.3) & (pixels[..., 1] < 0.3)
    red = (pixels[..., 0] > 0.8) & (pixels[..., 1] < 0.3) & (pixels[..., 2] < 0.3)
    assert blue.sum() > 50 and red.sum() > 50, 'first layer blue, last layer red'


@needs_chromium
def test_mouse_drag_rotates_the_view(page, tmp_path):
    dragged = tmp_path / 'dragged.html'
    dragged.write_text(page.read_text().replace('</body>', DRAG, 1))
    dom, console = _chromium(dragged, tmp_path, '--dump-dom')
    assert console == []
    body = _body(dom)
    assert int(body['frames']) >= 2 and float(body['yaw']) == pytest.approx(-0.6 + 0.8)
    _chromium(page, tmp_path, f'--screenshot={tmp_path / "before.png"}')
    _chromium(dragged, tmp_path, f'--screenshot={tmp_path / "after.png"}')
    before, after = image.imread(tmp_path / 'before.png'), image.imread(tmp_path / 'after.png')
    assert np.abs(before - after).max(axis=2).mean() > 0.01


@needs_chromium
def test_console_check_catches_a_script_error(tmp_path):
    broken = tmp_path / 'broken.html'
    broken.write_text('<html><body><script>undefinedFunction();</script></body></html>')
    _, console = _chromium(broken, tmp_path, '--dump-dom')
    assert any('Uncaught ReferenceError' in line for line in console)
