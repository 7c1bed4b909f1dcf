# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Covered upward regions: a collar under a wider part still gets a skin parallel to it.

A chess piece's collar, a blade's back under a rib, a ledge under an overhang: an upward
region that something of the part lies above.  It is finished by a skin of ``skin_layers``
curved layers parallel to it (a column of :mod:`decompose` with a ceiling): the region seen
from below is a ceiling, a height over XY, the skin's layers keep under it (``headroom``)
and no deeper than the skin, and the flat layers below end where the skin begins: a flat
section gives up only the skin's band at its height (``taken``), between the ceiling and its
copy the skin's depth lower along each face's normal.  The core beside and under the skin
(the stem that rises through a collar) and the wider part above are sliced flat as before.
"""

from typing import Optional

import numpy as np
import shapely
import trimesh


class Ceiling:
    """An upward region seen from below: its surface as a height over XY, mm."""

    def __init__(self, triangles: np.ndarray, skin_mm: float) -> None:
        """Keep the region's triangles (m, 3, 3), mm, and index their XY shadows.

        ``skin_mm`` is the skin's depth; ``floor`` the triangles that much lower along their
        normals (each moved down skin / n_z), where the flat layers under the skin end.
        """
        flat = shapely.polygons(triangles[:, :, :2])
        keep = shapely.area(flat) > 1e-12
        self.triangles, self.skin_mm = triangles[keep], skin_mm
        self.tree = shapely.STRtree(flat[keep])
        self.top = float(self.triangles[:, :, 2].max())
        normals = trimesh.triangles.normals(self.triangles)[0]
        self.floor = self.triangles - np.outer(skin_mm / normals[:, 2], [0.0, 0.0, 1.0])[:, None]
        self.bottom = float(self.floor[:, :, 2].min())
        self.drop = float(skin_mm / normals[:, 2].min())

    def __reduce__(self) -> tuple:
        """Pickle the triangles alone: the index is built again where it is unpickled."""
        return Ceiling, (self.triangles, self.skin_mm)

    def heights(self, points: np.ndarray) -> np.ndarray:
        """Return the ceiling's height (k,) over points (k, 2 or 3), -inf off its shadow, mm."""
        found, tri = self.tree.query(shapely.points(points[:, :2]), predicate='intersects')
        height = np.full(len(points), -np.inf)
        a, b, c = (self.triangles[tri, k] for k in range(3))
        u, v, p = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2], points[found, :2] - a[:, :2]
        det = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
        s = (p[:, 0] * v[:, 1] - p[:, 1] * v[:, 0]) / det
        t = (u[:, 0] * p[:, 1] - u[:, 1] * p[:, 0]) / det
        np.maximum.at(height, found, a[:, 2] + s * (b[:, 2] - a[:, 2]) + t * (c[:, 2] - a[:, 2]))
        return height

    def headroom(self, points: np.ndarray) -> np.ndarray:
        """Return how far the ceiling lies above points (k, 3), mm; -1 off its shadow."""
        height = self.heights(points)
        return np.where(np.isfinite(height), height - points[:, 2], -1.0)

    def taken(self, z: float) -> shapely.Geometry:
        """Return the skin's band in a flat section at z: under the ceiling, over its floor.

        Only faces whose ceiling crosses z to z + the deepest floor drop count: above that
        a face's ceiling and floor both lie above z, and their shadows cancel.
        """
        near = (self.triangles[:, :, 2].max(axis=1) > z) & (
            self.triangles[:, :, 2].min(axis=1) < z + self.drop)
        ceiling = _shadow_above(self.triangles[near], z)
        if ceiling is None:
            return shapely.Polygon()
        floor = _shadow_above(self.floor[near], z)
        return ceiling if floor is None else ceiling.difference(floor)


def _shadow_above(triangles: np.ndarray, z: float) -> Optional[shapely.Geometry]:
    """Return the XY shadow of the triangles' parts above height z (None when there is none)."""
    high = triangles[:, :, 2].max(axis=1) > z
    if not high.any():
        return None
    vertices = triangles[high].reshape(-1, 3)
    faces = np.arange(len(vertices)).reshape(-1, 3)
    vertices, faces, _ = trimesh.intersections.slice_faces_plane(
        vertices, faces, plane_normal=[0.0, 0.0, 1.0], plane_origin=[0.0, 0.0, z])
    if len(faces) == 0:
        return None
    pieces = shapely.polygons(vertices[faces][:, :, :2])
    pieces = pieces[shapely.area(pieces) > 1e-12]
    try:   # the pieces tile the shadow (a ceiling faces up): 5-50 x faster than union_all
        return shapely.coverage_union_all(pieces).buffer(0)
    except shapely.errors.GEOSException:   # cut edges that meet a hair apart
        return shapely.union_all(pieces).buffer(0)
