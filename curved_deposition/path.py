# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 6: join the filled layers bottom to top into ONE continuous path with nozzle axes."""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Toolpath:
    """One continuous deposition path in the part frame.

    points : (n, 3) float, mm, execution order
    axes : (n, 3) float, unit nozzle axis (pointing away from deposited material)
    layer : (n,) int, layer index, 0 = printed first
    extrude : (n,) bool, True when the move from row i-1 to row i deposits material
    """

    points: np.ndarray
    axes: np.ndarray
    layer: np.ndarray
    extrude: np.ndarray

    @property
    def steps(self) -> np.ndarray:
        """Lengths of the n-1 moves between consecutive points, mm."""
        return np.linalg.norm(np.diff(self.points, axis=0), axis=1)

    @property
    def length_mm(self) -> float:
        """Total length of the depositing moves, mm."""
        return float(self.steps[self.extrude[1:]].sum())

    @property
    def travel_moves(self) -> int:
        """Number of moves that do not deposit (0 for one continuous path)."""
        return int((~self.extrude[1:]).sum())
