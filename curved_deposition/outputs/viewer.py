# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
One self-contained HTML file showing the part and the path coloured by layer, rotatable.

No network at view time: the data (quantised to 16 bits over the bounding box, base64) and a
small 2D-canvas renderer are inlined. The part is drawn as translucent shaded triangles sorted
back to front, the path as one polyline per layer in the marker colours (blue first, red last).
Drag to rotate, wheel to zoom, a slider shows the layers up to a chosen one. For display only,
the mesh is decimated by vertex clustering and the path by a uniform stride that keeps every
layer's first and last point.
"""

import base64
import html
import json
import logging
from pathlib import Path
from typing import Optional

import numpy as np
import trimesh

from curved_deposition.geometry.frames import layer_colour
from curved_deposition.geometry.path import Toolpath

LOG = logging.getLogger(__name__)
QUANT = 32767.0


def decimate_mesh(mesh: trimesh.Trimesh, max_faces: int) -> tuple:
    """
    Return vertices (m, 3) and faces (f, 3) with f <= max_faces, by vertex clustering on a grid.

    The grid cell starts at 1/200 of the largest extent and grows by 1.5x until few enough
    faces survive; clustered vertices move to their cluster mean.
    """
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    extent = float(np.ptp(vertices, axis=0).max()) or 1.0
    cell = extent / 200.0
    while len(faces) > max_faces:
        _, cluster = np.unique(_cell_keys(vertices, cell), return_inverse=True)
        merged = cluster[faces]
        keep = ((merged[:, 0] != merged[:, 1]) & (merged[:, 1] != merged[:, 2])
                & (merged[:, 0] != merged[:, 2]))
        if keep.sum() <= max_faces:
            count = np.bincount(cluster)
            vertices = np.column_stack([np.bincount(cluster, vertices[:, k]) / count
                                        for k in range(3)])
            used, faces = np.unique(merged[keep], return_inverse=True)
            vertices, faces = vertices[used], faces.reshape(-1, 3)
            break
        cell *= 1.5
    return vertices, faces


def _cell_keys(vertices: np.ndarray, cell: float) -> np.ndarray:
    """One int64 per vertex numbering its grid cell, in the lexicographic order of (x, y, z)."""
    cells = np.floor(vertices / cell).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    return (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]


def decimate_path(toolpath: Toolpath, max_points: int) -> np.ndarray:
    """Return indices of path points to draw: a uniform stride plus each layer's ends."""
    n = len(toolpath.points)
    stride = max(1, int(np.ceil(n / max_points)))
    ends = np.flatnonzero(np.diff(toolpath.layer))
    keep = np.concatenate([np.arange(0, n, stride), ends, ends + 1, [n - 1]])
    return np.unique(keep)


def _pack(values: np.ndarray, dtype: str) -> str:
    """Return base64 of the array in little-endian ``dtype``."""
    return base64.b64encode(np.ascontiguousarray(values, dtype=dtype).tobytes()).decode('ascii')


def viewer_data(part_mesh: Optional[trimesh.Trimesh], toolpath: Toolpath,
                max_faces: int = 6000, max_points: int = 40000) -> dict:
    """Return the JSON-ready scene: quantised mesh and path, layer runs and colours."""
    rows = decimate_path(toolpath, max_points)
    points = np.asarray(toolpath.points, dtype=float)[rows]
    vertices, faces = (np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    if part_mesh is not None:
        vertices, faces = decimate_mesh(part_mesh, max_faces)
    everything = np.vstack([points, vertices])
    low, high = everything.min(axis=0), everything.max(axis=0)
    centre, half = (low + high) / 2.0, max(float((high - low).max()) / 2.0, 1e-9)
    layer = np.asarray(toolpath.layer)[rows]
    starts = np.concatenate([[0], np.flatnonzero(np.diff(layer)) + 1])
    values = np.unique(toolpath.layer)
    rank = {int(v): k for k, v in enumerate(values)}
    colours = []
    for k in range(len(values)):
        colours.append([round(c, 3) for c in layer_colour(k, len(values))[:3]])
    return {
        'half_mm': half, 'centre_mm': centre.round(4).tolist(),
        'path': _pack(np.round((points - centre) / half * QUANT), '<i2'),
        'runs': [[int(s), rank[int(layer[s])]] for s in starts],
        'layers': [int(v) for v in values], 'colours': colours,
        'vertices': _pack(np.round((vertices - centre) / half * QUANT), '<i2'),
        'faces': _pack(faces, '<u4'),
        'points_total': int(len(toolpath.points)), 'faces_total':
            int(len(part_mesh.faces)) if part_mesh is not None else 0,
    }


def write_viewer(part_mesh: Optional[trimesh.Trimesh], toolpath: Toolpath, path: Path,
                 title: str = 'curved_deposition plan', max_faces: int = 6000,
                 max_points: int = 40000) -> Path:
    """
    Write the self-contained HTML viewer of the part (may be None) and the path; return path.

    max_faces, max_points : display budget after decimation (the file grows ~8 bytes a point
        and ~24 bytes a face)
    """
    scene = json.dumps(viewer_data(part_mesh, toolpath, max_faces, max_points))
    page = (PAGE.replace('@TITLE@', html.escape(title))
            .replace('@DATA@', scene.replace('</', '<\\/')))
    Path(path).write_text(page, encoding='utf-8')
    LOG.info('wrote viewer %s (%.0f kB)', path, len(page) / 1024)
    return Path(path)


PAGE = r"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@TITLE@</title>
<style>
html, body { margin: 0; height: 100%; background: #fff; font: 13px sans-serif; color: #222; }
canvas { display: block; width: 100%; height: 100%; cursor: grab; touch-action: none; }
#panel { position: absolute; top: 8px; left: 8px; background: rgba(255,255,255,.85);
         padding: 6px 8px; border-radius: 4px; }
#panel input[type=range] { width: 160px; vertical-align: middle; }
</style></head>
<body data-status="loading">
<canvas id="view"></canvas>
<div id="panel"><b>@TITLE@</b><br>
<label><input type="checkbox" id="show-part" checked> part</label>
&nbsp; layers up to <input type="range" id="upto" min="0" value="0"> <span id="upto-label"></span>
<br><span id="info"></span><br><small>drag: rotate &middot; wheel: zoom</small></div>
<script id="plan-data" type="application/json">@DATA@</script>
<script>
'use strict';
const scene = JSON.parse(document.getElementById('plan-data').textContent);
function unpack(text, Kind) {
  const bytes = Uint8Array.from(atob(text), (c) => c.charCodeAt(0));
  return new Kind(bytes.buffer);
}
const path = unpack(scene.path, Int16Array);
const verts = unpack(scene.vertices, Int16Array);
const faces = unpack(scene.faces, Uint32Array);
const canvas = document.getElementById('view');
const ctx = canvas.getContext('2d');
const upto = document.getElementById('upto');
const showPart = document.getElementById('show-part');
const view = { yaw: -0.6, pitch: 0.5, zoom: 0.8 };
upto.max = scene.layers.length - 1;
upto.value = scene.layers.length - 1;
document.getElementById('info').textContent = scene.layers.length + ' layers, ' +
  scene.points_total + ' path points (' + path.length / 3 + ' drawn), ' +
  scene.faces_total + ' faces (' + faces.length / 3 + ' drawn)';

function rgb(c, k) {
  return 'rgb(' + Math.round(255 * c[0] * k) + ',' + Math.round(255 * c[1] * k) + ',' +
    Math.round(255 * c[2] * k) + ')';
}

function project(src) {
  // rotate about z by yaw, then tilt by pitch about x; orthographic screen coordinates
  const cy = Math.cos(view.yaw), sy = Math.sin(view.yaw);
  const cp = Math.cos(view.pitch), sp = Math.sin(view.pitch);
  const s = view.zoom * Math.min(canvas.width, canvas.height) / 2 / 32767;
  const out = new Float32Array(src.length);
  for (let i = 0; i < src.length; i += 3) {
    const x = cy * src[i] - sy * src[i + 1];
    const y = sy * src[i] + cy * src[i + 1];
    const z = src[i + 2];
    const y2 = cp * y - sp * z;
    const z2 = sp * y + cp * z;
    out[i] = canvas.width / 2 + s * x;
    out[i + 1] = canvas.height / 2 - s * z2;
    out[i + 2] = s * y2;  // depth, same scale: larger is farther
  }
  return out;
}

function drawPart() {
  const p = project(verts);
  const n = faces.length / 3;
  const order = new Uint32Array(n);
  const depth = new Float32Array(n);
  for (let f = 0; f < n; f++) {
    order[f] = f;
    depth[f] = p[3 * faces[3 * f] + 2] + p[3 * faces[3 * f + 1] + 2] +
      p[3 * faces[3 * f + 2] + 2];
  }
  order.sort((a, b) => depth[b] - depth[a]);
  for (const f of order) {
    const a = 3 * faces[3 * f], b = 3 * faces[3 * f + 1], c = 3 * faces[3 * f + 2];
    const u = [p[b] - p[a], p[b + 1] - p[a + 1], p[b + 2] - p[a + 2]];
    const v = [p[c] - p[a], p[c + 1] - p[a + 1], p[c + 2] - p[a + 2]];
    const nx = u[1] * v[2] - u[2] * v[1], ny = u[2] * v[0] - u[0] * v[2];
    const nz = u[0] * v[1] - u[1] * v[0];
    const shade = 0.35 + 0.65 * Math.abs(nz) / (1e-12 + Math.hypot(nx, ny, nz));
    ctx.fillStyle = rgb([0.62, 0.64, 0.7], shade);
    ctx.beginPath();
    ctx.moveTo(p[a], p[a + 1]); ctx.lineTo(p[b], p[b + 1]); ctx.lineTo(p[c], p[c + 1]);
    ctx.closePath();
    ctx.fill();
  }
}

function drawPath() {
  const p = project(path);
  const last = Number(upto.value);
  const count = path.length / 3;
  let strokes = 0;
  ctx.lineWidth = 1.2;
  ctx.globalAlpha = 1.0;
  for (let r = 0; r < scene.runs.length; r++) {
    const [start, rank] = scene.runs[r];
    if (rank > last) continue;
    const end = r + 1 < scene.runs.length ? scene.runs[r + 1][0] : count;
    ctx.strokeStyle = rgb(scene.colours[rank], 1);
    ctx.beginPath();
    ctx.moveTo(p[3 * start], p[3 * start + 1]);
    for (let i = start + 1; i < end; i++) ctx.lineTo(p[3 * i], p[3 * i + 1]);
    ctx.stroke();
    strokes++;
  }
  return strokes;
}

let frames = 0;
function render() {
  const ratio = window.devicePixelRatio || 1;
  canvas.width = Math.round(canvas.clientWidth * ratio);
  canvas.height = Math.round(canvas.clientHeight * ratio);
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (showPart.checked && faces.length) {
    ctx.globalAlpha = 0.28;
    drawPart();
  }
  const strokes = drawPath();
  document.getElementById('upto-label').textContent = scene.layers[Number(upto.value)];
  frames++;
  document.body.dataset.status = 'rendered';
  document.body.dataset.frames = frames;
  document.body.dataset.strokes = strokes;
  document.body.dataset.yaw = view.yaw.toFixed(3);
}

let drag = null;
canvas.addEventListener('pointerdown', (e) => {
  drag = { x: e.clientX, y: e.clientY };
  canvas.style.cursor = 'grabbing';
});
window.addEventListener('pointerup', () => { drag = null; canvas.style.cursor = 'grab'; });
window.addEventListener('pointermove', (e) => {
  if (!drag) return;
  view.yaw += 0.01 * (e.clientX - drag.x);
  view.pitch = Math.max(-0.2, Math.min(Math.PI, view.pitch + 0.01 * (e.clientY - drag.y)));
  drag = { x: e.clientX, y: e.clientY };
  render();
});
canvas.addEventListener('wheel', (e) => {
  e.preventDefault();
  view.zoom *= Math.exp(-0.001 * e.deltaY);
  render();
}, { passive: false });
upto.addEventListener('input', render);
showPart.addEventListener('change', render);
window.addEventListener('resize', render);
render();
</script></body></html>
"""
