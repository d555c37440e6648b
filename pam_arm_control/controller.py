"""The sliding-mode controller of section 3: ΔP = (1/b)(u_eq + u_sw) (eq. 23-24) with a law
of ``pam_arm_control.law``, swapped bumplessly; beyond the paper, the actuator limit it knows
(anti-windup) and the velocity from a differentiator. No ROS here.

Everything works on floats and, unchanged, on numpy arrays (one entry per Monte Carlo run).
"""

from __future__ import annotations

from pam_arm_control.conditions import asta_conditions, sta_conditions
from pam_arm_control.differentiator import Differentiator
from pam_arm_control.law import (
    AdaptiveSuperTwisting,
    ControllerConfig,
    SuperTwisting,
    checked,
    make_law,
)
from pam_arm_control.nonlinearities import saturation
from pam_arm_sim.model import Model, preset

__all__ = ["SlidingModeController", "make_controller", "gain_conditions"]

#: Time constant [s] of the mean switching term handed to a new law (see
#: ``SlidingModeController.switch``): long against the CSMC's one-step chattering, short
#: against the reference (whose fastest sine has a period of 11 s).
HANDOVER_FILTER = 0.05


def make_differentiator(config: ControllerConfig) -> Differentiator | None:
    """The differentiator ``velocity_source`` asks for, or None for the measured q̇."""
    if config.velocity_source == "differentiator":
        return Differentiator(config.differentiator_lipschitz)
    return None


def make_controller(config: ControllerConfig, model) -> SlidingModeController:
    """The controller ``config`` describes, cancelling the f0 of ``model`` (a Model, or a
    BatchModel for a batch): what the node and the offline loops build.

    Parameters
    ----------
    config : ControllerConfig
        The controller's parameters: its law and gains, surface slope, limit, differentiator.
    model : Model or BatchModel
        The nominal model whose f0 (eq. 23's u_eq) the controller cancels.
    """
    return SlidingModeController(model, make_law(config), config.surface_slope,
                                 config.delta_p_limit, make_differentiator(config))


class SlidingModeController:
    """ΔP = (1/b)(u_eq + u_sw) (eq. 23-24) with a switching law that can be swapped bumplessly.

    Parameters
    ----------
    model : Model or BatchModel
        The nominal model whose f0 the equivalent control cancels (eq. 24).
    law : Csmc, SuperTwisting or AdaptiveSuperTwisting
        The switching term.
    surface_slope : float
        λ of s = ė + λe (eq. 19), > 0.
    limit : float
        The actuator's |ΔP| limit [kPa] the controller knows (``delta_p_limit``): ΔP is
        clipped there and the law conditioned while clipped (no windup); 0 = none.
    differentiator : Differentiator or None
        Where q̇ comes from (``velocity_source``): None = the measured q̇ given to
        :meth:`update`, else this differentiator of the measured q.
    """

    def __init__(self, model: Model, law, surface_slope: float = 1.0, limit: float = 0.0,
                 differentiator: Differentiator | None = None) -> None:
        self.model = model
        self.law = law
        self.surface_slope = checked("surface_slope", surface_slope)
        self.limit = checked("delta_p_limit", limit)
        self.differentiator = differentiator
        self.u_sw_mean = 0.0
        self._s = 0.0
        self._qdot = 0.0  # the last measured q̇, handed to a differentiator put in mid-run
        self._dt = self._mean_gain = 0.0

    @property
    def model(self):
        """The nominal model whose f0 is cancelled; may be replaced between steps."""
        return self._model

    @model.setter
    def model(self, model) -> None:
        self._model = model
        self._f0 = model.f
        self._b = model.b

    def update(self, q, qdot, q_d, qdot_d, qddot_d, dt):
        """One control step from the state (q, q̇) and the reference (q_d, q̇_d, q̈_d) at the
        same time, dt [s] after the previous step.

        Returns
        -------
        tuple
            (e, ė, s, u_eq, u_sw, ΔP): e [rad], ė [rad/s], s [rad/s], u_eq and u_sw [rad/s²],
            ΔP [kPa]. With a differentiator, ė is of its q̇ (``qdot`` is then unused); with a
            limit, ΔP is clipped and u_sw is what the law asked for before the clip.
        """
        lam = self.surface_slope
        if self.differentiator is not None:
            qdot = self.differentiator.update(q, dt)
        else:
            self._qdot = qdot
        e = q - q_d
        e_dot = qdot - qdot_d
        s = e_dot + lam * e
        u_eq = -self._f0(q, qdot) + qddot_d - lam * e_dot
        u_sw = self.law.switching(s, dt)
        if dt != self._dt:  # the gain of the mean's low-pass, computed once per step size
            self._dt, self._mean_gain = dt, min(dt / HANDOVER_FILTER, 1.0)
        self.u_sw_mean += (u_sw - self.u_sw_mean) * self._mean_gain
        self._s = s
        dp = (u_eq + u_sw) / self._b
        if self.limit:
            clipped = saturation(dp, self.limit)
            saturated = clipped != dp
            if saturated is not False:  # an array, or a float clipped
                self.law.condition(clipped * self._b - u_eq, saturated)
            dp = clipped
        return e, e_dot, s, u_eq, u_sw, dp

    def use_differentiator(self, differentiator: Differentiator | None) -> None:
        """Take q̇ from ``differentiator`` from the next step (None: the measured q̇ again).
        A differentiator put in mid-run starts from the last measured q̇, so that ė does not
        jump at the change.
        """
        if differentiator is not None and differentiator is not self.differentiator:
            differentiator.reset(self._qdot)
        self.differentiator = differentiator

    def configure(self, config: ControllerConfig, names: set) -> bool:
        """Take the parameters ``names`` just changed to ``config`` (the node's parameter
        change, or an offline loop's), from the next step; True when the law was switched
        (bumplessly, :meth:`switch`), else the law in force is retuned with no bump.
        """
        if "model" in names:
            self.model = preset(config.model)
        self.surface_slope = config.surface_slope
        self.limit = config.delta_p_limit
        if (config.velocity_source == "differentiator") != (self.differentiator is not None):
            self.use_differentiator(make_differentiator(config))
        elif self.differentiator is not None:
            self.differentiator.lipschitz = config.differentiator_lipschitz
        if "law" in names and config.law != self.law.name:
            self.switch(make_law(config))
            return True
        self.law.tune(config)
        return False

    def switch(self, law) -> None:
        """Put ``law`` in force from the next step, bumplessly.

        The new law is handed the mean switching term ū_sw (``u_sw`` low-passed over
        ``HANDOVER_FILTER``) and the last s. In sliding mode ū_sw is the equivalent control
        that cancels Δf (eq. 25-28): an STA integral started there takes over the mean ΔP
        with no transient. Handing over the last u_sw instead would start it at the CSMC's
        ±k extreme, keeping ΔP continuous for one step but pushing s off the surface for
        seconds (50 times the tracking error, in the paper's sines scenario).
        """
        law.reset(self.u_sw_mean, self._s)
        self.law = law

    def reset(self) -> None:
        """Back to the state of a new controller."""
        self.law.reset()
        if self.differentiator is not None:
            self.differentiator.reset()
        self.u_sw_mean = 0.0
        self._s = 0.0
        self._qdot = 0.0

    def snapshot(self) -> tuple:
        """The controller's state (the law's integral and the differentiator's included), for
        :meth:`restore`.
        """
        d = self.differentiator
        return (self.law, dict(vars(self.law)), d, None if d is None else dict(vars(d)),
                self.u_sw_mean, self._s, self._qdot)

    def restore(self, snapshot: tuple) -> None:
        """Back to a :meth:`snapshot`: undo an update whose ΔP could not be used."""
        law, state, d, d_state, self.u_sw_mean, self._s, self._qdot = snapshot
        vars(law).update(state)
        self.law = law
        if d is not None:
            vars(d).update(d_state)
        self.differentiator = d


def gain_conditions(controller: SlidingModeController, config: ControllerConfig):
    """The gain conditions of the law in force: eq. 30 for the STA, Shtessel et al.'s for
    the ASTA (with the differentiator's L when it gives q̇), None for the CSMC.
    """
    law = controller.law
    if isinstance(law, SuperTwisting):
        return sta_conditions(law, warn=False)
    if isinstance(law, AdaptiveSuperTwisting):
        lipschitz = config.differentiator_lipschitz if controller.differentiator else None
        return asta_conditions(law, lipschitz, warn=False)
    return None
