"""Sufficient conditions of the super-twisting laws' gains: eq. 30 of the paper (Levant's,
as printed) for the STA, and what Shtessel, Taleb & Plestan (2012) ask of the ASTA's
parameters. No ROS here.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Protocol

__all__ = ["StaConditions", "sta_conditions", "asta_conditions"]


class StaGains(Protocol):
    """The gains of a super-twisting law (eq. 29) that eq. 30 is about."""

    gain: float  #: λ
    integral_gain: float  #: W
    exponent: float  #: ρ


class AstaGains(Protocol):
    """The parameters of an adaptive-gain super-twisting law that its conditions are about."""

    initial_gain: float  #: α(0)
    min_gain: float  #: α_m
    mu: float  #: μ, the bound of the real sliding mode [rad/s]

    def beta(self, alpha: float) -> float:
        """β = 2εα + λ + 4ε², tied to α."""


@dataclass(frozen=True)
class StaConditions:
    """The sufficient conditions of eq. 30 (Levant's, as printed) for the super-twisting law.

    W > Φ/Γm, λ² ≥ 4ΦΓM(W + Φ)/(Γm²·Γm(W − Φ)), 0 < ρ ≤ 0.5.
    """

    W_min: float  #: Φ/Γm
    lambda_squared_min: float  #: the right-hand side of eq. 30's second condition
    W_ok: bool
    lambda_ok: bool
    rho_ok: bool

    @property
    def lambda_min(self) -> float:
        return math.sqrt(self.lambda_squared_min)

    @property
    def satisfied(self) -> bool:
        return self.W_ok and self.lambda_ok and self.rho_ok

    def explain(self, law: StaGains) -> str:
        """One sentence: which condition holds and which fails."""
        parts = [
            f"W = {law.integral_gain:g} {'>' if self.W_ok else '<='} Φ/Γm = {self.W_min:.4f}",
            f"λ² = {law.gain**2:.4f} {'>=' if self.lambda_ok else '<'} "
            f"{self.lambda_squared_min:.4f} "
            f"(λ ≥ {self.lambda_min:.4f})",
            f"ρ = {law.exponent:g} {'in' if self.rho_ok else 'outside'} (0, 0.5]",
        ]
        verdict = ("hold" if self.satisfied else
                   "fail: convergence is not guaranteed (they are sufficient, not necessary)")
        return "eq. 30: " + "; ".join(parts) + f" — the sufficient conditions {verdict}"


def sta_conditions(law: StaGains, phi: float = 0.5, gamma_min: float = 0.9,
                   gamma_max: float = 1.1, warn: bool = True) -> StaConditions:
    """Check eq. 30 for the gains of ``law`` with the bounds Φ, Γm, ΓM of section 3.

    With the paper's Φ = 0.5, Γm = 0.9, ΓM = 1.1 and W = 1: W > 0.5556 and λ² ≥ 9.0535
    (λ ≥ 3.009); the paper's 3.6885 is an arithmetic slip (docs/paper.md), so its λ = 2 breaks its
    own sufficient condition. Issues a :class:`UserWarning` when a condition fails.

    Parameters
    ----------
    law : StaGains
        The gains λ (``gain``), W (``integral_gain``) and ρ (``exponent``) of eq. 29, e.g. a
        ``SuperTwisting``.
    phi : float
        Φ [rad/s³], the bound of the perturbation's rate, |dΔf/dt| ≤ Φ (the paper's 0.5).
    gamma_min : float
        Γm, the lower bound of the input's gain γ in eq. 31 (the paper's 0.9).
    gamma_max : float
        ΓM, the upper bound of the input's gain γ in eq. 31 (the paper's 1.1).
    warn : bool
        Issue the :class:`UserWarning` when a condition fails.
    """
    W = law.integral_gain
    W_min = phi / gamma_min
    if W > phi:
        lam2_min = 4.0 * phi * gamma_max * (W + phi) / (gamma_min**2 * gamma_min * (W - phi))
    else:
        lam2_min = math.inf
    result = StaConditions(
        W_min=W_min,
        lambda_squared_min=lam2_min,
        W_ok=W > W_min,
        lambda_ok=law.gain**2 >= lam2_min,
        rho_ok=0.0 < law.exponent <= 0.5,
    )
    if warn and not result.satisfied:
        warnings.warn(result.explain(law), stacklevel=2)
    return result


@dataclass(frozen=True)
class AstaConditions:
    """What Shtessel, Taleb & Plestan (2012) ask of the ASTA's parameters, and where the
    paper's eq. 30 puts its gains.

    Theorem 1 of the source holds for any ε, λ, γ1, ω1 > 0 (the schema's ranges) once β is
    tied to α by β = 2εα + λ + 4ε² (by construction here); it asks the adaptation to start
    above its floor, α(0) > α_m, and μ to bound a real sliding mode the sampled loop can keep:
    μ above the accuracy of s, which with the differentiator is its error on q̇, about
    1.5·L·dt (see pam_arm_control.differentiator).
    """

    start_ok: bool  #: α(0) > α_m
    mu_floor: float  #: the accuracy of s that μ must exceed [rad/s] (0 with the measured q̇)
    mu_ok: bool
    alpha_eq30: float  #: the least α for which (α, β(α)/2) meets eq. 30 (inf: none up to 1e3)

    @property
    def satisfied(self) -> bool:
        return self.start_ok and self.mu_ok

    def explain(self, law: AstaGains) -> str:
        parts = [f"α(0) = {law.initial_gain:g} {'>' if self.start_ok else '<='} α_m = "
                 f"{law.min_gain:g}",
                 f"μ = {law.mu:g} {'>' if self.mu_ok else '<='} the accuracy of s "
                 f"{self.mu_floor:.4g} rad/s",
                 f"eq. 30 holds from α = {self.alpha_eq30:.4f} on (with W = β(α)/2)"]
        verdict = ("hold" if self.satisfied else "fail: α may grow without end (μ) or start "
                   "at its floor (α_m)")
        return "ASTA (Shtessel et al. 2012): " + "; ".join(parts) + f" — the conditions {verdict}"


def asta_conditions(law: AstaGains, lipschitz: float | None = None, dt: float = 0.001,
                    warn: bool = True) -> AstaConditions:
    """Check the ASTA ``law`` (an ``AdaptiveSuperTwisting``) as :class:`AstaConditions` says;
    ``lipschitz`` is the differentiator's L when q̇ comes from it (None: the measured q̇).
    Issues a :class:`UserWarning` when a condition fails.

    Parameters
    ----------
    law : AstaGains
        The law's α(0), α_m, μ and β(α), e.g. an ``AdaptiveSuperTwisting``.
    lipschitz : float, optional
        L of the differentiator when q̇ comes from it; None = the measured q̇.
    dt : float
        The control step [s]: with L, the accuracy of s is about 1.5·L·dt.
    warn : bool
        Issue the :class:`UserWarning` when a condition fails.
    """
    floor = 1.5 * lipschitz * dt if lipschitz else 0.0
    alpha_eq30 = math.inf
    for i in range(1, 1_000_001):  # α on a grid of 0.001 up to 1000
        alpha = i * 1e-3
        gains = SimpleNamespace(gain=alpha, integral_gain=law.beta(alpha) / 2.0, exponent=0.5)
        if sta_conditions(gains, warn=False).satisfied:
            alpha_eq30 = alpha
            break
    result = AstaConditions(start_ok=law.initial_gain > law.min_gain, mu_floor=floor,
                            mu_ok=law.mu > floor, alpha_eq30=alpha_eq30)
    if warn and not result.satisfied:
        warnings.warn(result.explain(law), stacklevel=2)
    return result

