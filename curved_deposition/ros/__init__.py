# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
The ROS 2 glue: the only part of the package that imports rclpy or *_msgs.

Message conversions, node support, the planner and executor nodes, the loopback sampler and
the demo.
"""
