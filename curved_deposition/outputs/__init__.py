# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
What a plan is written as (no ROS).

The plan folder, preview, 5-axis G-code, pose lists, the HTML viewer, the report and the MCAP
recording, whose messages are built without ROS.
"""
