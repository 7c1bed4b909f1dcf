# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Errors a user can act on; the CLI and the ROS nodes turn them into a one-line reply."""


class PlanError(ValueError):
    """The part or the request cannot be planned; the message says why and what to change."""


class MeshError(PlanError):
    """The part file is missing, unreadable, empty or broken beyond safe repair."""


class UnreachableError(PlanError):
    """The robot cannot reach some path points; the message names the first of them."""


class CollisionError(PlanError):
    """The robot, nozzle or holder would hit the table, the part or itself; names when and what."""


class PlanCancelled(Exception):
    """Planning was cancelled by the caller (raised from a progress callback)."""
