# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""curved_deposition: curved-layer continuous deposition paths for 6-DOF printing robots."""

__version__ = '0.1.0'
