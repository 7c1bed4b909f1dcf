# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
The method, one module per stage (no ROS).

mesh, layers, pieces (flattening), fill, mapping and path; shared helpers (meshtools), frames
and units (frames), quality checks and generated parts.
"""
