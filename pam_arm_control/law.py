"""The sliding-mode control laws of the paper, section 3. No ROS here.

Surface (eq. 19) s = ė + λe with e = q − q_d (eq. 16); control (eq. 23)
ΔP = u = (1/b)(u_eq + u_sw) with u_eq = −f0 + q̈_d − λė (eq. 24) and the switching term

* CSMC (eq. 26): u_sw = −k sign(s), or −k sat(s/φ) with a boundary layer φ > 0;
* super-twisting, STA (eq. 29 in place of u_sw): u_sw = −λ₂|s|^ρ sign(s) + z with
  z_{k+1} = z_k − W sign(s_k)·dt, z_0 = 0;
* adaptive-gain super-twisting, ASTA (``pam_arm_control.adaptive``).

With ``delta_p_limit`` > 0 the controller clips its ΔP to the actuator's limit and keeps the
super-twisting integral from winding up meanwhile (the conditioned super-twisting, see
:meth:`SuperTwisting.condition`); with 0 it is the paper's controller, the very floats.

sign(0) = 0. The paper uses λ for both the surface slope (eq. 19) and the STA's proportional
gain (eq. 29); they are two gains here, ``surface_slope`` and ``sta.gain`` (docs/paper.md).

Everything works on floats and, unchanged, on numpy arrays (one entry per Monte Carlo run).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pam_arm_common.names import LAWS, VELOCITY_SOURCES
from pam_arm_common.schema import (
    Config,
    parameter,
    realtime_priority_parameter,
    spec,
    wait_for_parameter,
)
from pam_arm_control.nonlinearities import saturation, sign
from pam_arm_sim.model import PRESETS

__all__ = [
    "ControllerConfig",
    "Csmc",
    "SuperTwisting",
    "AdaptiveSuperTwisting",
    "make_law",
]


@dataclass(frozen=True)
class ControllerConfig(Config):
    """The controller's parameters (the ROS names are the contract of docs/contracts.md)."""

    law: str = parameter("csmc", "switching law: csmc (eq. 26), sta (eq. 29) or asta (adaptive "
                         "gains, Shtessel et al. 2012); bumpless switch while running",
                         choices=LAWS)
    surface_slope: float = parameter(1.0, "λ of the surface s = ė + λe (eq. 19) [1/s]", low=0.0,
                                     low_open=True)
    csmc_gain: float = parameter(1.0, "k of u_sw = −k sign(s) (eq. 26) [rad/s²]",
                                 name="csmc.gain", low=0.0)
    csmc_boundary_layer: float = parameter(0.0, "φ of u_sw = −k sat(s/φ) in place of −k sign(s) "
                                           "(Slotine & Li 1991) [rad/s]; 0 = the relay",
                                           name="csmc.boundary_layer", low=0.0)
    sta_gain: float = parameter(2.0, "λ of the super-twisting u_sw = −λ|s|^ρ sign(s) + z "
                                "(eq. 29)", name="sta.gain", low=0.0)
    sta_integral_gain: float = parameter(1.0, "W of ż = −W sign(s) (eq. 29) [rad/s³]",
                                         name="sta.integral_gain", low=0.0)
    sta_exponent: float = parameter(0.5, "ρ of eq. 29, 0 < ρ ≤ 0.5 (eq. 30)",
                                    name="sta.exponent", low=0.0, low_open=True, high=0.5)
    asta_initial_gain: float = parameter(2.0, "α(0) of the adaptive super-twisting "
                                         "(Shtessel et al. 2012)", name="asta.initial_gain",
                                         low=0.0, low_open=True)
    asta_omega: float = parameter(2.0, "ω1 of the gain's rate ω1·√(γ1/2)", name="asta.omega",
                                  low=0.0, low_open=True)
    asta_gamma: float = parameter(2.0, "γ1 of the gain's rate ω1·√(γ1/2)", name="asta.gamma",
                                  low=0.0, low_open=True)
    asta_mu: float = parameter(0.01, "μ: α grows while |s| > μ and shrinks inside [rad/s]",
                               name="asta.mu", low=0.0, low_open=True)
    asta_min_gain: float = parameter(0.05, "α_m: below it α grows at η", name="asta.min_gain",
                                     low=0.0, low_open=True)
    asta_eta: float = parameter(0.1, "η: the rate of α below α_m", name="asta.eta", low=0.0,
                                low_open=True)
    asta_epsilon: float = parameter(0.25, "ε of β = 2εα + λ + 4ε²", name="asta.epsilon",
                                    low=0.0, low_open=True)
    asta_lambda: float = parameter(0.75, "λ of β = 2εα + λ + 4ε² (not the surface slope)",
                                   name="asta.lambda", low=0.0, low_open=True)
    delta_p_limit: float = parameter(0.0, "the actuator limit |ΔP| the controller knows [kPa]: "
                                     "its ΔP is clipped there and the super-twisting integral "
                                     "conditioned (no windup); 0 = none (the paper)", low=0.0)
    velocity_source: str = parameter("measured", "the q̇ the law uses: measured (joint_states) "
                                     "or differentiator (Levant's, on the measured q alone)",
                                     choices=VELOCITY_SOURCES)
    differentiator_lipschitz: float = parameter(
        5.0, "L of the differentiator: a bound on |q̈| [rad/s²]", name="differentiator.lipschitz",
        low=0.0, low_open=True)
    model: str = parameter("paper", "nominal model f0 the law cancels: paper (Table 3) or "
                           "physical (Tables 1-2)", choices=tuple(PRESETS))
    reference_timeout: float = parameter(0.05, "warn that the reference is stale when the "
                                         "newest is older than this [s of sim time]", low=0.0,
                                         low_open=True)
    wait_for: tuple = wait_for_parameter("delta_p and controller_state")
    autostart: bool = parameter(True, "configure and activate at start (the lifecycle); "
                                "false: wait unconfigured for a transition", read_only=True)
    realtime_priority: int = realtime_priority_parameter("the threads that receive the states")


def checked(name: str, value) -> float:
    """A law's gain checked by its schema entry, so that a law built offline obeys the same
    rule as the node's parameter.
    """
    return spec(ControllerConfig, name).validate(value)


class Csmc:
    """Classical sliding-mode switching term u_sw = −k sign(s) (eq. 26). No state.

    With a boundary layer φ > 0, u_sw = −k sat(s/φ): the relay's continuous approximation of
    Slotine & Li, *Applied Nonlinear Control* (1991), section 7.3 — no chattering, at the
    price of s kept only within |s| ≲ φ·|Δf|/k instead of on s = 0. φ = 0 is the relay.

    Parameters
    ----------
    gain : float
        k of eq. 26, the relay's amplitude [rad/s², as b·ΔP].
    boundary_layer : float
        φ [rad/s], the width of the boundary layer; 0 = the relay (the paper).
    """

    name = "csmc"
    code = 0

    def __init__(self, gain: float = 1.0, boundary_layer: float = 0.0) -> None:
        self.gain = checked("csmc.gain", gain)
        self.boundary_layer = checked("csmc.boundary_layer", boundary_layer)

    def switching(self, s, dt):
        """u_sw for the surface value s; dt [s] is unused (the law has no state)."""
        if self.boundary_layer:
            return -self.gain * saturation(s / self.boundary_layer, 1.0)
        return -self.gain * sign(s)

    def condition(self, realizable, saturated) -> None:
        """Nothing to condition: the relay has no integral to wind up."""

    def reset(self, u_sw=0.0, s=0.0) -> None:
        """Nothing to reset: the relay has no state, so its first output is whatever it would
        have been had it run all along.
        """

    def tune(self, config: ControllerConfig) -> None:
        """Take the gain and the boundary layer from ``config``."""
        self.gain = config.csmc_gain
        self.boundary_layer = config.csmc_boundary_layer

    @property
    def integral(self):
        return 0.0


class SuperTwisting:
    """Super-twisting switching term (eq. 29): u_sw = −λ|s|^ρ sign(s) + z, ż = −W sign(s).

    The integral is advanced by the time since the previous call with the sign of the
    previous s, which is z_{k+1} = z_k − W sign(s_k)·dt of docs/contracts.md for a fixed step.

    Parameters
    ----------
    gain : float
        λ of eq. 29, the gain of the −λ|s|^ρ sign(s) term (the paper's 2; not the surface
        slope λ of eq. 19).
    integral_gain : float
        W of eq. 29, the integral's rate ż = −W sign(s) [rad/s³] (the paper's 1).
    exponent : float
        ρ of eq. 29, the power of |s| (the paper's 1/2; eq. 30 asks 0 < ρ ≤ 0.5).
    """

    name = "sta"
    code = 1

    def __init__(self, gain: float = 2.0, integral_gain: float = 1.0,
                 exponent: float = 0.5) -> None:
        self.gain = checked("sta.gain", gain)
        self.integral_gain = checked("sta.integral_gain", integral_gain)
        self.exponent = checked("sta.exponent", exponent)
        self.reset()

    def switching(self, s, dt):
        """u_sw for the surface value s, dt [s] after the previous call."""
        self.integral = self.integral - self.integral_gain * self._sign * dt
        sgn = sign(s)
        self._sign = sgn
        return -self.gain * abs(s) ** self.exponent * sgn + self.integral

    def condition(self, realizable, saturated) -> None:
        """Keep the integral from winding up while the actuator saturates: the conditioned
        super-twisting of Seeber & Reichhartinger, "Conditioned super-twisting algorithm for
        systems with saturated control action", Automatica 116 (2020) 108921.

        Conditioning (Hanus et al. 1987) integrates with the realizable s̃, the surface value
        for which this law would have asked exactly what the actuator gives: the switching
        term ``realizable`` = b·sat(ΔP) − u_eq, i.e. −λ⌈s̃⌋^ρ + z = realizable, so
        sign(s̃) = sign(z − realizable) and ż = −W sign(z − u_sw,realizable). Unsaturated,
        s̃ = s; saturated, z is drawn to what the actuator can realize, never past it. Called
        after :meth:`switching` with ``saturated`` true (or, on arrays, true where) the command
        was clipped.
        """
        _condition_integral(self, realizable, saturated)

    def reset(self, u_sw=0.0, s=0.0) -> None:
        """Clear the state; with (u_sw, s) from the law in force until now, start the integral
        where this law's output equals that u_sw (bumpless handover).
        """
        self._sign = 0.0
        self.integral = u_sw + self.gain * abs(s) ** self.exponent * sign(s)

    def tune(self, config: ControllerConfig) -> None:
        """Take the gains from ``config``; the integral z is kept, so a retune does not bump."""
        self.gain = config.sta_gain
        self.integral_gain = config.sta_integral_gain
        self.exponent = config.sta_exponent


def _condition_integral(law: SuperTwisting | AdaptiveSuperTwisting, realizable,
                        saturated) -> None:
    """The conditioning of z both super-twisting laws share (see
    :meth:`SuperTwisting.condition`): where saturated, the sign z integrates with is that of
    z − realizable.
    """
    if not isinstance(saturated, np.ndarray):
        if saturated:
            law._sign = sign(law.integral - realizable)
    elif saturated.any():
        law._sign = np.where(saturated, sign(law.integral - realizable), law._sign)


class AdaptiveSuperTwisting:
    """Adaptive-gain super-twisting, ASTA: Y. Shtessel, M. Taleb, F. Plestan, "A novel
    adaptive-gain supertwisting sliding mode controller: methodology and application",
    Automatica 48(5) (2012) 759-769, eq. 7-8 of its Theorem 1.

    ::

        u_sw = −α|s|^(1/2) sign(s) + z,    ż = −(β/2) sign(s),
        α̇ = ω1 √(γ1/2) sign(|s| − μ)  if α > α_m,  else η,    β = 2εα + λ + 4ε².

    α grows until a real second-order sliding mode |s| ≤ μ is kept, then shrinks: the gains
    follow the perturbation instead of its worst case. Discretized as the STA is: α and z are
    advanced by the time since the previous call with the previous s.

    The defaults start at the paper's STA (α(0) = 2 and β(0)/2 = 2·0.25·2/2 + 0.75/2 + 2·0.25²
    = 1 = W, ρ = 1/2) and let α fall to α_m = 0.05 on the paper's sines, where β/2 ≥ 0.5 keeps
    the integral tracking −Δf (rms error 9e-5 rad against the CSMC's 5e-4). μ = 0.01 rad/s
    lies above the accuracy of s with the differentiator (≈ 1.5·L·dt = 0.0075 at L = 5): with
    μ = 0.001 there α grows without end and the arm is lost; with the measured q̇ the tracking
    is the same for any μ from 1e-3 to 1e-2. The rate ω1√(γ1/2) = 2 /s moves α by its own
    size within a second, slow against the 1 kHz loop.

    While the actuator saturates (:meth:`condition`) z is conditioned as the STA's is, and α
    does not grow (a conditional integration, Åström & Hägglund, *Advanced PID Control*
    (2006) section 3.5): a larger gain cannot be realized then, and growing it would be the
    adaptive law's own windup.

    Parameters
    ----------
    initial_gain : float
        α(0), the gain α of the −α|s|^(1/2) sign(s) term at the start.
    omega : float
        ω1 of the adaptation α̇ = ω1 √(γ1/2) sign(|s| − μ), α's rate with γ1 (per second).
    gamma : float
        γ1 of the same adaptation.
    mu : float
        μ [rad/s]: the real sliding mode |s| ≤ μ that α grows until it keeps.
    min_gain : float
        α_m, the floor of α; at or below it α̇ = η.
    eta : float
        η, the rate α̇ at the floor (per second).
    epsilon : float
        ε of β = 2εα + λ + 4ε².
    lam : float
        λ of β = 2εα + λ + 4ε² (not the λ of eq. 29).
    """

    name = "asta"
    code = 2

    def __init__(self, initial_gain: float = 2.0, omega: float = 2.0, gamma: float = 2.0,
                 mu: float = 0.01, min_gain: float = 0.05, eta: float = 0.1,
                 epsilon: float = 0.25, lam: float = 0.75) -> None:
        self.initial_gain = checked("asta.initial_gain", initial_gain)
        self.omega = checked("asta.omega", omega)
        self.gamma = checked("asta.gamma", gamma)
        self.mu = checked("asta.mu", mu)
        self.min_gain = checked("asta.min_gain", min_gain)
        self.eta = checked("asta.eta", eta)
        self.epsilon = checked("asta.epsilon", epsilon)
        self.lam = checked("asta.lambda", lam)
        self.reset()

    @property
    def rate(self) -> float:
        """ω1 √(γ1/2), the speed of α [1/s per unit of α]."""
        return self.omega * (self.gamma / 2.0) ** 0.5

    def _derive(self) -> None:
        # What the 1 kHz step needs of the parameters, computed when they change.
        self._speed = self.rate
        self._half_beta_offset = self.lam / 2.0 + 2.0 * self.epsilon ** 2
        self._half_beta = self.epsilon * self.gain + self._half_beta_offset  # β(α)/2

    def beta(self, alpha):
        """β = 2εα + λ + 4ε² of eq. 8."""
        return 2.0 * self.epsilon * alpha + self.lam + 4.0 * self.epsilon ** 2

    def switching(self, s, dt):
        """u_sw for the surface value s, dt [s] after the previous call."""
        self.integral = self.integral - self._half_beta * self._sign * dt
        alpha = self.gain = self.gain + self._alpha_dot * dt
        self._half_beta = self.epsilon * alpha + self._half_beta_offset
        sgn = sign(s)
        self._sign = sgn
        magnitude = abs(s)
        rate = self._speed * sign(magnitude - self.mu)
        if isinstance(rate, np.ndarray) or isinstance(alpha, np.ndarray):
            rate = np.where(alpha > self.min_gain, rate, self.eta)
        elif not alpha > self.min_gain:
            rate = self.eta
        self._alpha_dot = rate
        return -alpha * magnitude ** 0.5 * sgn + self.integral

    def condition(self, realizable, saturated) -> None:
        """While saturated: z conditioned as :meth:`SuperTwisting.condition` does, α held from
        growing (see the class docstring).
        """
        _condition_integral(self, realizable, saturated)
        if not isinstance(saturated, np.ndarray):
            if saturated and self._alpha_dot > 0.0:
                self._alpha_dot = 0.0
        else:
            self._alpha_dot = np.where(saturated, np.minimum(self._alpha_dot, 0.0),
                                       self._alpha_dot)

    def reset(self, u_sw=0.0, s=0.0) -> None:
        """α back to α(0); z started where this law's output equals u_sw (as the STA's)."""
        self._sign = 0.0
        self._alpha_dot = 0.0
        self.gain = self.initial_gain
        self._derive()
        self.integral = u_sw + self.gain * abs(s) ** 0.5 * sign(s)

    def tune(self, config: ControllerConfig) -> None:
        """Take the parameters from ``config``; α and z are kept (no bump), α(0) applies at
        the next reset.
        """
        self.initial_gain = config.asta_initial_gain
        self.omega, self.gamma, self.mu = config.asta_omega, config.asta_gamma, config.asta_mu
        self.min_gain, self.eta = config.asta_min_gain, config.asta_eta
        self.epsilon, self.lam = config.asta_epsilon, config.asta_lambda
        self._derive()


def make_law(config: ControllerConfig):
    """The switching law that ``config.law`` names, with its gains.

    Parameters
    ----------
    config : ControllerConfig
        The controller's parameters: ``law`` and the gains of that law.
    """
    if config.law == "sta":
        return SuperTwisting(config.sta_gain, config.sta_integral_gain, config.sta_exponent)
    if config.law == "asta":
        return AdaptiveSuperTwisting(
            config.asta_initial_gain, config.asta_omega, config.asta_gamma, config.asta_mu,
            config.asta_min_gain, config.asta_eta, config.asta_epsilon, config.asta_lambda)
    return Csmc(config.csmc_gain, config.csmc_boundary_layer)
