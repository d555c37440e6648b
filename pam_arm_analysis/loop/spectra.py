"""The part of a signal above a cut-off frequency, and its spectrum: Welch's method as the
metrics measure chattering (:mod:`pam_arm_analysis.loop.metrics`, "High-frequency part").
No ROS here.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["high_frequency", "high_frequency_share", "power_spectrum"]


def high_frequency(t, x, cutoff: float = 10.0, settle: float = 0.0,
                   segment: float = 1.0) -> tuple[float, float]:
    """Share and RMS of the part of x above ``cutoff`` [Hz], over t ≥ ``settle``.

    Welch's method on the samples at t ≥ settle (taken as uniform at the median step):
    segments of ``segment`` seconds overlapping by half, each with its least-squares line
    removed and a Hann window, their power above the cut-off averaged and corrected for the
    window. Removing each segment's line keeps the large, slow part of ΔP (the gravity
    compensation, up to ≈ 900 kPa) from leaking above the cut-off, and the overlapping
    windows weigh every instant alike, so chattering counts wherever it happens. The share
    is the mean square above the cut-off over the variance of x.

    Returns
    -------
    (share [1], rms [unit of x]) : tuple of float
        (0, 0) for a signal with no variation; NaN for fewer than 8 samples.
    """
    t, x = np.asarray(t, float), np.asarray(x, float)
    mask = t >= settle
    if np.count_nonzero(mask) < 8:
        return math.nan, math.nan
    variance = float(np.var(x[mask]))
    if variance == 0.0:
        return 0.0, 0.0
    freqs, power, window = _welch(t[mask], x[mask], segment)
    length = len(window)
    # Parseval: Σ (x w)² = Σ_k power_k / L, and Σ (x w)² ≈ mean square · Σ w².
    mean_square = float(power[:, freqs > cutoff].sum(axis=1).mean()
                        / length / np.sum(window * window))
    return mean_square / variance, math.sqrt(mean_square)


def _welch(t: np.ndarray, x: np.ndarray, segment: float):
    """(frequencies [Hz], one-sided power of each segment, the window) of Welch's method as
    :func:`high_frequency` describes it, on at least 8 samples taken as uniform.
    """
    n = len(x)
    dt = float(np.median(np.diff(t)))
    length = min(n, max(8, round(segment / dt)))
    hop = max(1, length // 2)
    starts = np.arange(0, n - length + 1, hop)
    pieces = x[starts[:, None] + np.arange(length)]
    ramp = np.arange(length) - (length - 1) / 2.0
    pieces = pieces - pieces.mean(axis=1, keepdims=True)
    pieces -= np.outer(pieces @ ramp / (ramp @ ramp), ramp)
    window = np.hanning(length)
    power = np.abs(np.fft.rfft(pieces * window, axis=1)) ** 2
    power[:, 1:(length + 1) // 2] *= 2.0  # both halves of the spectrum; not 0 or Nyquist
    return np.fft.rfftfreq(length, dt), power, window


def power_spectrum(t, x, settle: float = 0.0,
                   segment: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density of x over t ≥ ``settle``, by the Welch's method of
    :func:`high_frequency`.

    Returns
    -------
    (frequencies [Hz], density [unit of x squared per Hz]) : tuple of arrays
        Empty for fewer than 8 samples.
    """
    t, x = np.asarray(t, float), np.asarray(x, float)
    mask = t >= settle
    if np.count_nonzero(mask) < 8:
        return np.array([]), np.array([])
    freqs, power, window = _welch(t[mask], x[mask], segment)
    dt = float(np.median(np.diff(t[mask])))
    return freqs, power.mean(axis=0) * dt / np.sum(window * window)


def high_frequency_share(t, x, cutoff: float = 10.0, settle: float = 0.0) -> float:
    """Share of the power of x above ``cutoff`` [Hz] over t ≥ ``settle``: :func:`high_frequency`."""
    return high_frequency(t, x, cutoff, settle)[0]
