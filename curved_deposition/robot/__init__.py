# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
The robot side of the core (no ROS).

Robot models (model, hexapod), IK (ik), timing (timing) and the joint stage that ties them
together (joints).
"""
