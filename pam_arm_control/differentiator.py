"""Levant's robust exact differentiator, first order: q̇ from the measured q alone. No ROS here.

A. Levant, "Robust exact differentiation via sliding mode technique", Automatica 34(3)
(1998) 379-384, in the form and with the gains of A. Levant, "Higher-order sliding modes,
differentiation and output-feedback control", Int. J. Control 76(9/10) (2003) 924-941:

    ż0 = −λ1 L^(1/2) |z0 − f|^(1/2) sign(z0 − f) + z1,    ż1 = −λ0 L sign(z0 − f),

λ1 = 1.5, λ0 = 1.1, with L ≥ |f̈| (here f = q and L a bound on |q̈| [rad/s²]). z0 → f and
z1 → ḟ in finite time. Discretized for the fixed sampling step τ as Levant (2003, section
6) does, by the explicit Euler step with the output error of the last sample; for the first
order this is also the "proper discretization" of Livne & Levant, Automatica 50 (2014),
whose Taylor terms start at z2. Its accuracy, after the transient:

* exact samples: |z0 − f| ≤ μ0 L τ², |z1 − ḟ| ≤ μ1 L τ (on f of degree ≤ 1, q̈ = 0, the error
  of z1 is a chattering of that order around the exact slope);
* samples with noise |ν| ≤ ε: |z0 − f| ≤ μ0 ε, |z1 − ḟ| ≤ μ1 (L ε)^(1/2), which is the best
  order any differentiator can do with only |f̈| ≤ L known (Levant 1998).

Everything works on floats and, unchanged, on numpy arrays (one entry per run of a batch).
"""

from __future__ import annotations

from pam_arm_control.nonlinearities import sign

__all__ = ["Differentiator", "LAMBDA_1", "LAMBDA_0"]

LAMBDA_1 = 1.5  #: λ1 of Levant (2003), the gain of the |z0 − f|^(1/2) term (times L^(1/2))
LAMBDA_0 = 1.1  #: λ0 of Levant (2003), the gain of the relay on ż1 (times L)


class Differentiator:
    """z0 ≈ q, z1 ≈ q̇ from samples of q (see the module docstring).

    Parameters
    ----------
    lipschitz : float
        L > 0, a bound on |q̈| [rad/s²] (the Lipschitz constant of q̇).
    """

    def __init__(self, lipschitz: float) -> None:
        if not lipschitz > 0.0:
            raise ValueError(f"differentiator.lipschitz = {lipschitz!r}: must be > 0")
        self.lipschitz = lipschitz
        self.reset()

    @property
    def lipschitz(self) -> float:
        return self._lipschitz

    @lipschitz.setter
    def lipschitz(self, value: float) -> None:
        self._lipschitz = value
        self._k1 = LAMBDA_1 * value ** 0.5
        self._k0 = LAMBDA_0 * value

    def reset(self, derivative=0.0) -> None:
        """Start again: the next sample sets z0, and z1 starts at ``derivative`` (the q̇ known
        then: 0 from rest, the measured q̇ at a handover from ``velocity_source: measured``).
        """
        self.z0 = None
        self.z1 = derivative
        self._error = 0.0  # z0 − f at the last sample

    def update(self, f, dt):
        """The derivative estimate z1 at the sample ``f`` taken ``dt`` [s] after the last one.

        z is advanced over the step just ended with the error of the last sample (explicit
        Euler), then the error of this sample is kept for the next step.
        """
        if self.z0 is None:
            self.z0 = f + 0.0 * self.z1  # a copy, shaped like the runs of a batch
            self.z1 = self.z1 + 0.0 * f
            return self.z1
        error = self._error
        root = abs(error) ** 0.5
        sgn = sign(error)
        self.z0 = self.z0 + dt * (self.z1 - self._k1 * root * sgn)
        self.z1 = self.z1 - dt * self._k0 * sgn
        self._error = self.z0 - f
        return self.z1
