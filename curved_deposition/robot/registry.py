# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Build a robot from its config by kind: the one module that knows every kind of robot.

``model`` defines the robot config and the serial arm, ``hexapod`` the parallel platform on top
of it; this module sits above both, so neither imports the other's users.
"""

from typing import Any

from curved_deposition.errors import PlanError
from curved_deposition.robot.hexapod import Hexapod
from curved_deposition.robot.model import Robot, RobotConfig, SerialArm

KINDS = {'serial': SerialArm, 'hexapod': Hexapod}


def load_robot(robot: str, **overrides: Any) -> Robot:
    """Build the robot named ``robot`` (config/<robot>.yaml), with config overrides."""
    config = RobotConfig.load(robot, **overrides)
    if config.kind not in KINDS:
        raise PlanError(f'{config.name}: kind must be one of {sorted(KINDS)}, got {config.kind!r}')
    return KINDS[config.kind](config)
