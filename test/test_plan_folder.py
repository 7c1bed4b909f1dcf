# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The plan folder's JSON: numpy values written as plain JSON."""

import numpy as np

from curved_deposition.outputs.plan_folder import summary_json


def test_summary_json_accepts_numpy_values():
    text = summary_json({'n': np.int64(3), 'v': np.array([1.5, 2.0]), 'ok': np.bool_(True)})
    assert text == '{"n": 3, "ok": true, "v": [1.5, 2.0]}'
