# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Graded skins: a top with peaks, valleys and saddles finished by one conformal cap.

Curved layers at one depth below such a top, clipped at a flat split height, fall apart into
islands under its peaks (each a sub-volume and a travel move), and the flat layers reach up
into its valleys.  Instead the top gets a skin of ``skin_layers`` layers parallel to it, one
layer height apart, and below the skin the layers are graded down to a plane z_f: the
distance phi to the upper surface is remapped on every vertical line of the level-set grid,

    psi = phi                                          where phi <= D (the skin),
    psi = D + (phi - D) (Psi - D) / (phi_f - D)        below it,

phi_f being phi at z_f on that line, so that every level of psi reaches z_f together and every
layer is the whole top.  A graded layer is thicker under the peaks than under the valleys;
z_f lies low enough that its thickness stays within ``stretch`` of its mean either way
(``layers.RING_STRETCH``: how far rings widen or close up to keep the bead's section).
"""

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class Skin:
    """Where a graded cap goes: its skin depth D, total depth Psi, split height and reach, mm."""

    skin_mm: float
    depth_mm: float
    z_f: float
    reach_mm: float

    def floor(self, values: np.ndarray, origin: np.ndarray, step: float) -> np.ndarray:
        """Return phi_f, phi at z_f on each vertical line of a distance grid, mm.

        Lines where it is no deeper than the skin (off the part, or under a lower upward
        face) take the median of the others.
        """
        k = int(round((self.z_f - origin[2]) / step))
        floor = values[:, :, min(max(k, 0), values.shape[2] - 1)].copy()
        deep = floor > self.skin_mm + 0.5 * step
        floor[~deep] = np.median(floor[deep]) if deep.any() else self.depth_mm
        return floor

    def remap(self, values: np.ndarray, floor: np.ndarray) -> np.ndarray:
        """Return the graded field psi of a distance grid's values phi (see the module)."""
        scale = (self.depth_mm - self.skin_mm) / (floor - self.skin_mm)
        return np.where(values <= self.skin_mm, values,
                        self.skin_mm + (values - self.skin_mm) * scale[:, :, None])

    def slab(self, floor: np.ndarray, origin: np.ndarray, step: float, vertices: np.ndarray,
             faces: np.ndarray, depth: float, h: float) -> float:
        """Mean slab thickness, mm, of the layer at psi = ``depth``: h in the skin.

        Below the skin the local slab is h (phi_f - D) / (Psi - D) on each vertical line; the
        mean is taken over the layer's faces by area, so that area x slab is its volume.
        """
        if depth <= self.skin_mm:
            return h
        corners = vertices[faces]
        area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                             corners[:, 2] - corners[:, 0]), axis=1)
        ij = np.round((corners.mean(axis=1)[:, :2] - origin[:2]) / step).astype(int)
        ij = np.clip(ij, 0, np.array(floor.shape) - 1)
        local = (floor[ij[:, 0], ij[:, 1]] - self.skin_mm) / (self.depth_mm - self.skin_mm)
        return float(h * np.average(local, weights=area)) if area.sum() > 0 else h


def skin_for(top_low: float, top_high: float, bed: float, h: float, layers: int,
             stretch: float) -> Optional[Skin]:
    """Return the graded cap of a top spanning ``top_low``..``top_high`` above the ``bed``, mm.

    The skin is ``layers`` layers of h; below it the graded band is at least relief /
    (stretch - 1 / stretch) and one layer deep at the top's lowest point, so that its slabs
    vary by at most ``stretch`` squared; z_f lies whole layers of h below the top's middle
    height, so that the graded slabs are about h thick on average.  None when the part is
    too low for that band (the 50 mm ribbed dome, 11 mm of relief on a 2 mm base, deposited
    0.92 x its volume graded from the bed).
    """
    relief = top_high - top_low
    skin = layers * h
    band = max(relief / (stretch - 1.0 / stretch), h)
    middle = 0.5 * (top_low + top_high)
    count = max(1, int(math.ceil((middle - top_low + band) / h - 1e-9)))
    z_f = max(middle - skin - count * h, bed)
    low = top_low - skin - z_f
    if low <= 0.0 or (low + relief) / low > stretch ** 2:
        return None
    count = max(1, int(round((middle - skin - z_f) / h)))
    return Skin(skin_mm=skin, depth_mm=skin + count * h, z_f=float(z_f),
                reach_mm=float(top_high - z_f + h))
