"""How the side studies measure tracking: over which samples, and when a law has lost the arm.
No ROS here.

The delay, robustness and rig studies score a run the same way: on the sines over t ≥
:data:`~pam_arm_analysis.loop.metrics.SETTLE` (the reaching phase from q0 = 1 rad left out),
on the steps over the last ``SETTLE`` seconds of each level (how well a level is held once
reached); a law whose RMS error there exceeds :data:`LOST` has stopped tracking.
"""

from __future__ import annotations

import numpy as np

from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.metrics import SETTLE
from pam_arm_analysis.loop.simulate import Run

__all__ = ["LOST", "tracking_window"]

#: RMS tracking error [rad] above which a law has stopped tracking: 2.9°, about 8 % of the
#: sines' own RMS swing of 0.61 rad. The paper's laws are two (CSMC, 0.48 mrad) and four
#: (STA, 2.4 µrad) decades below it; a loop that has lost the arm is at 0.5-2 rad.
LOST = 0.05


def tracking_window(run: Run, profile: str) -> np.ndarray:
    """The samples over which tracking is measured: t ≥ SETTLE on the sines, the last
    SETTLE seconds of each level on the steps (how well a level is held once reached).
    """
    t = np.asarray(run.t)
    if profile == "sines":
        return t >= SETTLE
    starts = metrics.detect_steps(t, run.q_d)
    ends = list(starts) + [float(t[-1] + run.dt)]
    mask = np.zeros(len(t), bool)
    for end in ends:
        mask |= (t >= end - SETTLE) & (t < end)
    return mask
