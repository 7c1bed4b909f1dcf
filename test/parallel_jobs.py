# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Jobs for test_parallel's pools: module-level, so that a helper process can import them."""

import os
from typing import Optional, Tuple

from curved_deposition import parallel


def keep_pid(job: Tuple[str, int]) -> int:
    """Keep this process's pid under the job's key; return the pid."""
    token, key = job
    parallel.keep(token, key, os.getpid())
    return os.getpid()


def kept_pid(job: Tuple[str, int]) -> Tuple[int, Optional[int]]:
    """Return this process's pid and the pid kept here under the job's key (None if none)."""
    token, key = job
    return os.getpid(), parallel.kept(token, key)
