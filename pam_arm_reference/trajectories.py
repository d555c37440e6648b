"""Reference trajectories q_d(t) with their derivatives, computed analytically. No ROS here.

Each trajectory is a frozen value, called with the time t [s] and returning
(q_d [rad], q̇_d [rad/s], q̈_d [rad/s²]) as Python floats.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass

from pam_arm_common.names import PROFILES
from pam_arm_common.schema import Config, parameter, require, spec, wait_for_parameter

__all__ = ["Sines", "Steps", "ReferenceConfig", "make_reference"]



@dataclass(frozen=True)
class Sines:
    """q_d = offset + amplitude·Σ_i sin(2π f_i t) (eq. 32 with f = 0.02, 0.05, 0.09 Hz)."""

    offset: float = math.pi / 2
    amplitude: float = 0.5
    frequencies: tuple = (0.02, 0.05, 0.09)

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", _entry("sines.offset", self.offset))
        object.__setattr__(self, "amplitude", _entry("sines.amplitude", self.amplitude))
        freqs = _entry("sines.frequencies", self.frequencies)
        _bounded_sines(self.amplitude, freqs)
        object.__setattr__(self, "frequencies", freqs)

    @functools.cached_property
    def _omegas(self) -> tuple[float, ...]:
        """The angular frequencies ω_i = 2π f_i [rad/s], made once (at the first call)."""
        return tuple(2.0 * math.pi * f for f in self.frequencies)

    def __call__(self, t: float) -> tuple[float, float, float]:
        a = self.amplitude
        q = qd = qdd = 0.0
        for w in self._omegas:
            sin_wt = math.sin(w * t)
            q += sin_wt
            qd += w * math.cos(w * t)
            qdd -= w * w * sin_wt
        return self.offset + a * q, a * qd, a * qdd


@dataclass(frozen=True)
class Steps:
    """Piecewise-constant q_d: ``positions[i]`` from ``times[i]`` on (the first level also
    before ``times[0]``); q̇_d = q̈_d = 0 between the jumps. The paper's test: 50° from 0 s,
    150° from 20 s.
    """

    times: tuple = (0.0, 20.0)
    positions: tuple = (0.872665, 2.617994)

    def __post_init__(self) -> None:
        times = _entry("steps.times", self.times)
        positions = _entry("steps.positions", self.positions)
        _one_level_per_start(times, positions)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)

    def __call__(self, t: float) -> tuple[float, float, float]:
        i = max(bisect.bisect_right(self.times, t) - 1, 0)
        return self.positions[i], 0.0, 0.0


def _bounded_sines(amplitude: float, frequencies: tuple) -> None:
    """|q̈_d| ≤ |a|·Σ(2πf_i)²: a sum that overflows (f = 1e300 Hz) would put ±inf on the loop."""
    bound = abs(amplitude) * sum((2.0 * math.pi * f) * (2.0 * math.pi * f) for f in frequencies)
    require(math.isfinite(bound), "sines.frequencies", list(frequencies),
            "too large: q̈_d = a·Σ(2πf)² overflows")


def _increasing(times: tuple) -> bool:
    return all(a < b for a, b in zip(times, times[1:]))


def _one_level_per_start(times: tuple, positions: tuple) -> None:
    require(len(times) == len(positions), "steps.positions", list(positions),
            f"must have as many entries as steps.times ({len(times)})")


@dataclass(frozen=True)
class ReferenceConfig(Config):
    """The reference node's parameters (the ROS names are the contract of docs/contracts.md)."""

    profile: str = parameter("sines", "sines (eq. 32) or steps", choices=PROFILES)
    sines_offset: float = parameter(math.pi / 2, "offset of the sum of sines [rad]",
                                    name="sines.offset")
    sines_amplitude: float = parameter(0.5, "amplitude of each sine [rad]",
                                       name="sines.amplitude")
    sines_frequencies: tuple = parameter((0.02, 0.05, 0.09), "frequency of each sine [Hz]",
                                         name="sines.frequencies", low=0.0, min_length=1)
    steps_times: tuple = parameter((0.0, 20.0), "time each level starts [s]", name="steps.times",
                                   min_length=1, rule=_increasing,
                                   rule_text="must be strictly increasing")
    steps_positions: tuple = parameter((0.872665, 2.617994), "level from each start time [rad]",
                                       name="steps.positions")
    wait_for: tuple = wait_for_parameter("reference")

    def check(self) -> None:
        _one_level_per_start(self.steps_times, self.steps_positions)
        _bounded_sines(self.sines_amplitude, self.sines_frequencies)


def _entry(name: str, value):
    """``value`` checked by the schema entry of parameter ``name``: a trajectory built offline
    obeys the same rules as the node's parameters.
    """
    return spec(ReferenceConfig, name).validate(value)


def make_reference(config: ReferenceConfig):
    """The trajectory ``config.profile`` names.

    Parameters
    ----------
    config : ReferenceConfig
        The reference's parameters: ``profile`` and that profile's values.
    """
    if config.profile == "steps":
        return Steps(config.steps_times, config.steps_positions)
    return Sines(config.sines_offset, config.sines_amplitude, config.sines_frequencies)
