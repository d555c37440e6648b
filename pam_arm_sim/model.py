"""The arm and its two muscles as equations: eq. 1-2 and 14-15 of the paper.

No ROS here. The model is written once and evaluated on Python floats (one run, the
plant node) or on numpy arrays (:class:`BatchModel`, many parameter sets at once).

The paper prints eq. 14 with slips; what is encoded here follows ``docs/paper.md``:

* δ6 = −r²(b3b **+** b3t)/(ml² + I): both dampers add (the printed minus gives ±0.00091,
  which is not in Table 3);
* eq. 9 is P_b = P0b **−** ΔP, the only form from which eq. 12 and b = 2r/(ml² + I) follow;
* Table 3 was computed with I = 1/6 kg·m², not the 1.667 of Table 2. Preset ``paper`` is
  Table 3 as printed; preset ``physical`` derives δ from Tables 1-2 with I = 1.667, so every
  δ and b is (5 + 1/6)/(5 + 1.667) ≈ 0.775 of Table 3;
* eq. 10-11 (x_t = (π/2 + q)r, x_b = (π/2 − q)r) are kept as printed, as Table 3 uses them.

Column choice (eq. 7): for q̇ > 0 the bicep is deflated and the tricep inflated (Table 3's
"q̇ > 0" column); otherwise, q̇ = 0 included, the "q̇ < 0" column.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from math import cos

import numpy as np

__all__ = [
    "ArmParameters",
    "Model",
    "BatchModel",
    "PRESETS",
    "TABLE_1",
    "TABLE_2",
    "TABLE_3",
    "derive",
    "preset",
    "rk4_step",
    "rk4_lag_step",
]

@dataclass(frozen=True)
class MuscleParameters:
    """Table 1: spring K(x) = k1 x² + k2 x + k3 and damper B(ẋ) = b1 ẋ² + b2 ẋ + b3 (eq. 5-6)
    of one muscle in one state (inflated or deflated), Repperger et al. 1998.
    """

    k1: float
    k2: float
    k3: float
    b1: float
    b2: float
    b3: float


@dataclass(frozen=True)
class ArmParameters:
    """Table 2: the arm. SI units except pressures, in kPa as in the paper."""

    m: float = 20.0  #: mass at the end of the arm [kg]
    l: float = 0.5  #: arm length [m]  # noqa: E741 (Table 2's symbol)
    I: float = 1.667  #: arm moment of inertia [kg·m²], as printed (see docs/paper.md)  # noqa: E741 (Table 2's symbol)
    g: float = 9.81  #: gravity [m/s²]
    r: float = 0.05  #: pulley radius [m]
    P0b: float = 400.0  #: initial bicep pressure [kPa]
    P0t: float = 400.0  #: initial tricep pressure [kPa]

    def __post_init__(self) -> None:
        for name in ("m", "l", "I", "g", "r"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"arm parameter {name} = {value!r}: must be finite and > 0")
        for name in ("P0b", "P0t"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"arm parameter {name} = {value!r}: must be finite")


TABLE_1 = {
    "inflated": MuscleParameters(k1=1.6, k2=-10.9, k3=27.1, b1=0.04, b2=-1.3, b3=12.6),
    "deflated": MuscleParameters(k1=3.6, k2=-20.7, k3=47.23, b1=0.12, b2=-2.49, b3=14.48),
}
TABLE_2 = ArmParameters()


def _column(bicep: MuscleParameters, tricep: MuscleParameters, arm: ArmParameters) -> tuple:
    """δ1..δ8 of eq. 14 for one muscle state, with δ6's sign corrected (docs/paper.md)."""
    r, pi = arm.r, math.pi
    J = arm.m * arm.l**2 + arm.I
    b, t = bicep, tricep
    return (
        -(r**3) * (b.k1 + t.k1) / J,
        (1.5 * pi * r**4 * (b.k1 - t.k1) + r**3 * (b.k2 - t.k2)) / J,
        -(1.5 * pi * r**4 * (b.k1 - t.k1) + pi * r**3 * (b.k2 + t.k2) + r**2 * (b.k3 + t.k3)) / J,
        -(r**4) * (b.b1 + t.b1) / J,
        r**3 * (b.b2 - t.b2) / J,
        -(r**2) * (b.b3 + t.b3) / J,
        -arm.g * arm.l * arm.m / J,
        -(
            r * (arm.P0b - arm.P0t)
            + pi * r**4 / 8 * (t.k1 - b.k1)
            + pi * r**3 / 4 * (t.k2 - b.k2)
            + pi * r**2 / 2 * (t.k3 - b.k3)
        )
        / J,
    )


def _eq1_torque(inertia, qddot, d7, cos_q):
    """τ = (ml² + I) q̈ + mgl cos q (eq. 1), with mgl/(ml² + I) = −δ7 (eq. 14)."""
    return inertia * (qddot - d7 * cos_q)


def _eq15(q, qdot, cos_q, d):
    """F = δ1 q³ + δ2 q² + δ3 q + δ4 q̇³ + δ5 q̇² + δ6 q̇ + δ7 cos q + δ8 (eq. 15), for one
    column d = (δ1..δ8); floats or broadcasting arrays alike.
    """
    d1, d2, d3, d4, d5, d6, d7, d8 = d
    return ((d1 * q + d2) * q + d3) * q + ((d4 * qdot + d5) * qdot + d6) * qdot + d7 * cos_q + d8


@dataclass(frozen=True, slots=True)
class Model:
    """q̈ = f(q, q̇) + b·ΔP (eq. 14-15), one parameter set, evaluated on Python floats.

    Parameters
    ----------
    positive, negative : tuple of 8 float
        δ1..δ8 for q̇ > 0 and for q̇ ≤ 0.
    b : float
        Input gain [rad/s² per kPa].
    r : float
        Pulley radius [m]; with b it gives the inertia ml² + I = 2r/b that turns q̈ into the
        muscle torque τ of eq. 1-2.
    """

    positive: tuple
    negative: tuple
    b: float
    r: float = TABLE_2.r

    def __post_init__(self) -> None:
        for name in ("positive", "negative"):
            column = tuple(float(x) for x in getattr(self, name))
            if len(column) != 8 or not all(math.isfinite(x) for x in column):
                raise ValueError(f"model {name} = {column!r}: must be 8 finite numbers δ1..δ8")
            object.__setattr__(self, name, column)
        if not (math.isfinite(self.b) and self.b > 0.0):
            raise ValueError(f"model b = {self.b!r}: must be finite and > 0")

    @property
    def inertia(self) -> float:
        """ml² + I [kg·m²] = 2r/b (eq. 14)."""
        return 2.0 * self.r / self.b

    def f(self, q: float, qdot: float) -> float:
        """The drift f(q, q̇) of eq. 15 [rad/s²], column by the sign of q̇."""
        return _eq15(q, qdot, cos(q), self.positive if qdot > 0.0 else self.negative)

    def acceleration(self, q: float, qdot: float, delta_p: float) -> float:
        """q̈ = f(q, q̇) + b·ΔP [rad/s²], ΔP in kPa."""
        # f inlined: this runs four times a step.
        side = self.positive if qdot > 0.0 else self.negative
        return _eq15(q, qdot, cos(q), side) + self.b * delta_p

    def torque(self, q: float, qdot: float, delta_p: float) -> float:
        """Muscle torque τ = (F_t − F_b) r [N·m] of eq. 2, from eq. 1."""
        d7 = (self.positive if qdot > 0.0 else self.negative)[6]
        return _eq1_torque(self.inertia, self.acceleration(q, qdot, delta_p), d7, cos(q))

    def perturbed(self, uncertainty: float) -> Model:
        """The true plant of eq. 15: every δ_i becomes δ_i + Δδ_i with Δδ_i = uncertainty·δ_i;
        b is known exactly.
        """
        if not math.isfinite(uncertainty):
            raise ValueError(f"uncertainty = {uncertainty!r}: must be finite")
        scale = 1.0 + uncertainty
        return replace(
            self,
            positive=tuple(x * scale for x in self.positive),
            negative=tuple(x * scale for x in self.negative),
        )


class BatchModel:
    """The same equations on arrays: R parameter sets at once, for Monte Carlo runs.

    Parameters
    ----------
    model : Model
        The nominal parameter set.
    factors : array of shape (8, R)
        δ_i of run j is ``model``'s δ_i times ``factors[i, j]`` (both columns).
    """

    def __init__(self, model: Model, factors: np.ndarray) -> None:
        factors = np.asarray(factors, dtype=float)
        if factors.ndim != 2 or factors.shape[0] != 8:
            raise ValueError(f"factors shape {factors.shape}: must be (8, R)")
        self.model = model
        self.b = model.b
        self._positive = np.asarray(model.positive)[:, None] * factors
        self._negative = np.asarray(model.negative)[:, None] * factors

    def _column(self, qdot: np.ndarray) -> np.ndarray:
        return np.where(qdot > 0.0, self._positive, self._negative)

    def f(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """f(q, q̇) of eq. 15 for each run, column by the sign of each q̇."""
        return _eq15(q, qdot, np.cos(q), self._column(qdot))

    def acceleration(self, q, qdot, delta_p):
        """q̈ = f(q, q̇) + b·ΔP for each run."""
        return self.f(q, qdot) + self.b * delta_p

    def torque(self, q, qdot, delta_p):
        """τ [N·m] of eq. 1-2 for each run."""
        return _eq1_torque(self.model.inertia, self.acceleration(q, qdot, delta_p),
                           self._column(qdot)[6], np.cos(q))


def derive(arm: ArmParameters = TABLE_2, muscles: dict = TABLE_1) -> Model:
    """δ1..δ8 and b from Tables 1-2 by eq. 14 (with δ6 corrected, docs/paper.md)."""
    inflated, deflated = muscles["inflated"], muscles["deflated"]
    return Model(
        positive=_column(bicep=deflated, tricep=inflated, arm=arm),
        negative=_column(bicep=inflated, tricep=deflated, arm=arm),
        b=2.0 * arm.r / (arm.m * arm.l**2 + arm.I),
        r=arm.r,
    )


#: Table 3 as printed (δ3 has one value for both columns there).
TABLE_3 = Model(
    positive=(-0.00012581, -0.0002257, -0.033579, -1.9355e-07, -2.879e-05, -0.013103, -18.9871,
              0.015115),
    negative=(-0.00012581, 0.0002257, -0.033579, -1.9355e-07, 2.879e-05, -0.013103, -18.9871,
              -0.015115),
    b=0.019355,
)

PRESETS = {
    "paper": TABLE_3,
    "physical": derive(TABLE_2),  # Table 2 as printed, I = 1.667
}


def preset(name: str) -> Model:
    """The nominal model by name: ``paper`` (Table 3) or ``physical`` (Tables 1-2, I = 1.667).

    Parameters
    ----------
    name : str
        ``paper`` or ``physical``.
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"model = {name!r}: must be one of {', '.join(PRESETS)}") from None


def rk4_step(
    acceleration: Callable, q, qdot, delta_p, dt: float
) -> tuple:
    """One classic Runge-Kutta step of q̈ = acceleration(q, q̇, ΔP) over dt with ΔP held.

    Works on floats or arrays; returns (q, q̇) at t + dt.
    """
    h = 0.5 * dt
    a1 = acceleration(q, qdot, delta_p)
    v2 = qdot + h * a1
    a2 = acceleration(q + h * qdot, v2, delta_p)
    v3 = qdot + h * a2
    a3 = acceleration(q + h * v2, v3, delta_p)
    v4 = qdot + dt * a3
    a4 = acceleration(q + dt * v3, v4, delta_p)
    sixth = dt / 6.0
    return (
        q + sixth * (qdot + 2.0 * (v2 + v3) + v4),
        qdot + sixth * (a1 + 2.0 * (a2 + a3) + a4),
    )


def rk4_lag_step(
    acceleration: Callable, q, qdot, p, command, tau: float, dt: float
) -> tuple:
    """One classic Runge-Kutta step of the arm with a first-order pressure lag.

    The state is (q, q̇, ΔP_a): q̈ = acceleration(q, q̇, ΔP_a) and
    dΔP_a/dt = (ΔP_c − ΔP_a)/τ with the command ΔP_c held over the step, so the arm sees
    the applied pressure difference at each stage, as a valve and a muscle volume that fill
    with a time constant τ would make it. The same four stages as :func:`rk4_step`, with a
    third component. Works on floats or arrays; returns (q, q̇, ΔP_a) at t + dt.

    Parameters
    ----------
    p : float or array
        ΔP_a at t [kPa].
    command : float or array
        ΔP_c [kPa], held over [t, t + dt].
    tau : float
        τ > 0 [s].
    """
    h = 0.5 * dt
    rate = 1.0 / tau
    a1 = acceleration(q, qdot, p)
    d1 = (command - p) * rate
    v2 = qdot + h * a1
    p2 = p + h * d1
    a2 = acceleration(q + h * qdot, v2, p2)
    d2 = (command - p2) * rate
    v3 = qdot + h * a2
    p3 = p + h * d2
    a3 = acceleration(q + h * v2, v3, p3)
    d3 = (command - p3) * rate
    v4 = qdot + dt * a3
    p4 = p + dt * d3
    a4 = acceleration(q + dt * v3, v4, p4)
    d4 = (command - p4) * rate
    sixth = dt / 6.0
    return (
        q + sixth * (qdot + 2.0 * (v2 + v3) + v4),
        qdot + sixth * (a1 + 2.0 * (a2 + a3) + a4),
        p + sixth * (d1 + 2.0 * (d2 + d3) + d4),
    )
