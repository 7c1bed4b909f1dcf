# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Wall time and peak memory per planning stage, for summary.json and the benches."""

from collections import defaultdict
import resource
import time
from typing import Dict


class StageClock:
    """Accumulates wall time per stage and the process's peak memory at the end of each."""

    def __init__(self) -> None:
        self.seconds: Dict[str, float] = defaultdict(float)
        self.peak_mib: Dict[str, float] = {}

    def run(self, stage: str, fn, *args, **kwargs):
        """Call fn(*args, **kwargs), charging its time to ``stage``."""
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            self.seconds[stage] += time.perf_counter() - start
            self.peak_mib[stage] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    def charge(self, spent: Dict[str, float], wall: float) -> None:
        """Charge ``wall`` seconds to stages in proportion to ``spent`` (work shared out)."""
        total = sum(spent.values())
        for stage, seconds in spent.items():
            self.seconds[stage] += wall * seconds / total
            self.peak_mib[stage] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
