"""The static nonlinearities the laws and the differentiator share: sign and saturation, each
for a float or, unchanged, a numpy array (one entry per run of a batch). No ROS here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sign", "saturation"]


def sign(x):
    """sign(x) with sign(0) = 0, for a float or an array (NaN gives 0)."""
    return (x > 0.0) * 1.0 - (x < 0.0)


def saturation(x, limit: float):
    """X clipped to [−limit, limit], for a float or an array."""
    if isinstance(x, np.ndarray):
        return np.clip(x, -limit, limit)
    return min(max(x, -limit), limit)
