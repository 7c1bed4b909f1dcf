"""curved_deposition: curved-layer continuous deposition paths for 6-DOF printing robots."""

__version__ = '0.1.0'
