"""What the rig's sensors make of the true state: an encoder and noisy signals. No ROS here.

The paper's controller reads the true q and q̇. A rig reads an encoder of finite resolution
and a velocity signal with noise, so :class:`Sensors` turns the true state at each step into
the measured one that ``joint_states`` carries and the controller sees:

    q_m = Δq·round(q/Δq) + σ_q·n_q,    q̇_m = q̇ + σ_v·n_v,

with Δq = ``position_resolution`` (0 = exact), σ_q = ``position_noise``, σ_v =
``velocity_noise`` and (n_q, n_v) standard normal, one pair per measured state in step order
from a generator seeded by ``noise_seed`` (numpy's PCG64), so a lockstep run with noise gives
the same floats every time. Rounding is half to even (Python's ``round``, ``numpy.round``).
"""

from __future__ import annotations

import numpy as np

from pam_arm_common.schema import finite

__all__ = ["Sensors", "BatchSensors"]

_BLOCK = 4096  # pairs drawn at once: one numpy call per 4096 steps instead of one a step


class Sensors:
    """The encoder and the noise of one run, on Python floats.

    Parameters
    ----------
    resolution : float
        Δq [rad], the encoder step (a 12-bit encoder: 2π/4096); 0 = exact.
    position_noise, velocity_noise : float
        σ_q [rad], σ_v [rad/s]: standard deviations of the Gaussian noise; 0 = none.
    seed : int
        Seed of the generator.
    """

    def __init__(self, resolution: float = 0.0, position_noise: float = 0.0,
                 velocity_noise: float = 0.0, seed: int = 0) -> None:
        self.resolution = finite("position_resolution", resolution, low=0.0)
        self.position_noise = finite("position_noise", position_noise, low=0.0)
        self.velocity_noise = finite("velocity_noise", velocity_noise, low=0.0)
        self.seed = seed
        self._rng = np.random.default_rng(seed)
        self._block: list = []
        self._next = 0

    @classmethod
    def from_config(cls, config) -> Sensors:
        """From a :class:`~pam_arm_sim.plant.PlantConfig`."""
        return cls(config.position_resolution, config.position_noise, config.velocity_noise,
                   config.noise_seed)

    @property
    def exact(self) -> bool:
        """True when the measured state is the true one (every sensor parameter 0)."""
        return not (self.resolution or self.position_noise or self.velocity_noise)

    def measure(self, q, qdot) -> tuple:
        """(q_m, q̇_m) of the true (q, q̇); draws one noise pair when any noise is on."""
        # Written out (no helper calls): it runs once a step, and calls cost here.
        resolution = self.resolution
        if resolution:
            q = resolution * round(q / resolution)
        sigma_q, sigma_v = self.position_noise, self.velocity_noise
        if sigma_q or sigma_v:
            i, block = self._next, self._block
            if i >= len(block):
                block = self._block = self._rng.standard_normal(2 * _BLOCK).tolist()
                i = 0
            self._next = i + 2
            q = q + sigma_q * block[i]
            qdot = qdot + sigma_v * block[i + 1]
        return q, qdot


class BatchSensors(Sensors):
    """The same sensors on R runs at once (arrays of R): one (2, R) draw per measured state,
    so run j of a batch has noise of its own, not that of a single run seeded j.
    """

    def __init__(self, runs: int, resolution: float = 0.0, position_noise: float = 0.0,
                 velocity_noise: float = 0.0, seed: int = 0) -> None:
        super().__init__(resolution, position_noise, velocity_noise, seed)
        self.runs = runs

    def measure(self, q, qdot) -> tuple:
        """(q_m, q̇_m), arrays of R, of the true (q, q̇)."""
        resolution = self.resolution
        if resolution:
            q = resolution * np.round(q / resolution)
        if self.position_noise or self.velocity_noise:
            n_q, n_v = self._rng.standard_normal((2, self.runs))
            q = q + self.position_noise * n_q
            qdot = qdot + self.velocity_noise * n_v
        return q, qdot
