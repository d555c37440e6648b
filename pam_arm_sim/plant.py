"""The simulated plant as a stepping object, and its parameters. No ROS here.

The plant node and the offline simulator both advance a :class:`Plant`: one RK4 step of the
true model per call, with the ΔP held over the step, after the input hygiene a real rig
wants (refuse non-finite or absurd commands, delay, saturate). Beyond the paper, and off by
default, the rig a real arm has: a first-order pressure lag integrated with the arm, and
sensors (:mod:`pam_arm_sim.sensors`) whose measurement is what the controller sees.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np

from pam_arm_common.names import MODES
from pam_arm_common.schema import (
    Config,
    finite,
    parameter,
    realtime_priority_parameter,
    require,
    wait_for_parameter,
)
from pam_arm_common.simtime import seconds
from pam_arm_sim.model import PRESETS, TABLE_2, BatchModel, Model, preset, rk4_lag_step, rk4_step
from pam_arm_sim.sensors import BatchSensors, Sensors

__all__ = ["PlantConfig", "Plant", "BatchPlant", "PLAUSIBLE_DELTA_P", "StateOutOfRange"]

#: A |ΔP| above this [kPa] is taken for garbage (a unit slip, a broken link), not a command:
#: it is refused like NaN. Real muscles work below 1000 kPa; the paper's runs stay below 1000.
PLAUSIBLE_DELTA_P = 1.0e4

#: (|q| [rad], |q̇| [rad/s]) past which the state has left every physical range: an arm that
#: has turned 150 times, or spins at 16 000 turns a second, is a diverged integration, and
#: the model's polynomial terms overflow soon after. The plant stops there.
STATE_BOUND = (1.0e3, 1.0e5)

#: The longest sim time [s] a run can count: its clock is int64 nanoseconds (a ROS time, a
#: bag's log time), so a ``duration`` or ``command_delay`` beyond it has no step count.
MAX_SIM_TIME = (2**63 - 1) / 1e9

#: A value of the state or the command: a float for one plant, an array of R for the R plants
#: of a :class:`BatchPlant`, which runs the same code element-wise.
FloatOrArray: TypeAlias = float | np.ndarray


class StateOutOfRange(ValueError):
    """The true state left :data:`STATE_BOUND`: the run cannot go on."""


def _whole_ns(dt: float) -> bool:
    return abs(round(dt * 1e9) - dt * 1e9) < 1e-3


@dataclass(frozen=True)
class PlantConfig(Config):
    """The plant's parameters (the ROS names are the contract of docs/contracts.md)."""

    mode: str = parameter("realtime", "realtime: step on a 1 kHz wall-clock grid with the latest "
                          "ΔP held; lockstep: step only when the ΔP for the published state has "
                          "arrived", choices=MODES, read_only=True)
    dt: float = parameter(0.001, "integration and publication step [s]", low=1e-6, high=0.1,
                          rule=_whole_ns, rule_text="must be a whole number of ns",
                          read_only=True)
    initial_position: float = parameter(1.0, "q0 [rad]", low=-10.0, high=10.0, read_only=True)
    initial_velocity: float = parameter(0.0, "q̇0 [rad/s]", low=-100.0, high=100.0,
                                        read_only=True)
    model: str = parameter("paper", "nominal model: paper (Table 3) or physical (Tables 1-2, "
                           "I = 1.667)", choices=tuple(PRESETS))
    uncertainty: float = parameter(0.05, "Δδ_i/δ_i of the true plant (eq. 15), all eight δ",
                                   low=-0.5, high=0.5)
    delta_p_limit: float = parameter(0.0, "saturate |ΔP| at this [kPa]; 0 = no limit (the paper); "
                                     "at P0 = 400 each muscle's pressure P0 ± ΔP stays in "
                                     "[0, 2·P0]", low=0.0)
    command_timeout: float = parameter(0.1, "no ΔP for this long [s] → safe state ΔP = 0 "
                                       "(realtime; in lockstep, how long to wait before saying so)",
                                       low=0.0, low_open=True)
    duration: float = parameter(0.0, "stop after this much sim time [s]; 0 = run on", low=0.0,
                                high=MAX_SIM_TIME)
    command_delay: float = parameter(0.0, "transport delay of ΔP [s], a whole number of steps",
                                     low=0.0, high=MAX_SIM_TIME)
    pressure_time_constant: float = parameter(
        0.0, "τ of the pressure lag dΔP_a/dt = (ΔP_c − ΔP_a)/τ [s]; 0 = none (the paper), else "
        "at least dt", low=0.0, read_only=True)
    position_resolution: float = parameter(0.0, "encoder step [rad] of the measured q (12 bits: "
                                           "2π/4096); 0 = exact", low=0.0)
    position_noise: float = parameter(0.0, "std of the Gaussian noise on the measured q [rad]",
                                      low=0.0)
    velocity_noise: float = parameter(0.0, "std of the Gaussian noise on the measured q̇ [rad/s]",
                                      low=0.0)
    noise_seed: int = parameter(0, "seed of the sensor noise", low=0, read_only=True)
    wait_for: tuple = wait_for_parameter("joint_states or /clock")
    realtime_priority: int = realtime_priority_parameter("the thread that steps on the clock")

    def check(self) -> None:
        # A duration that rounds to no step would mean "run on": the opposite of what was asked.
        require(self.duration == 0.0 or self.steps >= 1, "duration", self.duration,
                f"must be 0 (run on) or at least one step of dt = {self.dt:g} s")
        steps = self.command_delay / self.dt
        require(abs(steps - round(steps)) < 1e-6, "command_delay", self.command_delay,
                f"must be a whole number of steps of dt = {self.dt:g} s")
        # RK4 resolves a lag of one step and more (dt/τ ≤ 1); a shorter one is not a lag the
        # step can show, and past dt/τ ≈ 2.8 the integration diverges.
        tau = self.pressure_time_constant
        require(tau == 0.0 or tau >= self.dt, "pressure_time_constant", tau,
                f"must be 0 (no lag) or at least dt = {self.dt:g} s")

    @property
    def dt_ns(self) -> int:
        return round(self.dt * 1e9)

    @property
    def delay_steps(self) -> int:
        return round(self.command_delay / self.dt)

    @property
    def steps(self) -> int:
        """Steps in ``duration`` (0 = unbounded)."""
        return round(self.duration / self.dt)

    def true_model(self) -> Model:
        """f0 + Δf: the nominal preset with every δ_i scaled by 1 + uncertainty."""
        return preset(self.model).perturbed(self.uncertainty)


class Plant:
    """The true plant advanced in steps of dt with ΔP held (zero-order hold).

    State at step k: time k·dt, q [rad], q̇ [rad/s], and with a lag the applied ΔP_a [kPa]
    (``pressure``, 0 at the start). ``step(ΔP)`` applies, in order: refusal of a non-finite or
    implausible ΔP (the last good one is held instead, and counted), the transport delay
    (``delay_steps`` steps, zeros at the start), the saturation |ΔP| ≤ ``limit`` (0 = none),
    and one RK4 step: of (q, q̇) with the command held (``time_constant`` 0, the paper), or of
    (q, q̇, ΔP_a) with dΔP_a/dt = (ΔP_c − ΔP_a)/τ (:func:`~pam_arm_sim.model.rk4_lag_step`).
    Then the sensors measure the new state: ``q_m``, ``qdot_m`` (the true ones when exact).

    Parameters
    ----------
    model : Model
        The true plant f0 + Δf (eq. 15) to integrate, e.g. :meth:`PlantConfig.true_model`
        (a BatchModel in :class:`BatchPlant`).
    q0 : float
        q(0), the initial angle [rad].
    qdot0 : float
        q̇(0), the initial angular velocity [rad/s].
    dt : float
        The step [s], at least 1 ns.
    limit : float
        The saturation |ΔP| ≤ ``limit`` [kPa]; 0 = no limit (the paper).
    delay_steps : int
        The transport delay of ΔP in steps of dt; 0 = none (the paper).
    time_constant : float
        τ [s] of the pressure lag dΔP_a/dt = (ΔP_c − ΔP_a)/τ; 0 = no lag (the paper).
    sensors : Sensors, optional
        What measures ``q_m`` and ``qdot_m``; None = exact (the true state).
    """

    def __init__(self, model: Model | BatchModel, q0: float = 1.0, qdot0: float = 0.0,
                 dt: float = 0.001, limit: float = 0.0, delay_steps: int = 0, *,
                 time_constant: float = 0.0, sensors: Sensors | None = None) -> None:
        self.set_model(model)
        self.dt = finite("dt", dt, low=0.0, low_open=True)
        self.dt_ns = round(dt * 1e9)
        require(self.dt_ns >= 1, "dt", dt, "must be at least 1 ns")
        self.q: FloatOrArray = finite("initial_position", q0)
        self.qdot: FloatOrArray = finite("initial_velocity", qdot0)
        self.k = 0
        self.limit = finite("delta_p_limit", limit, low=0.0)
        self.rejected: int | np.ndarray = 0
        self.last_good: FloatOrArray = 0.0  #: the last ΔP that passed the hygiene [kPa]
        #: the command held over the last step, after the clip [kPa]
        self.applied: FloatOrArray = 0.0
        self.commanded: FloatOrArray = 0.0  #: the same before the clip [kPa]
        self.time_constant = finite("pressure_time_constant", time_constant, low=0.0)
        self.pressure: FloatOrArray = 0.0  #: ΔP_a now [kPa] (with a lag; see :attr:`acting`)
        self._line: deque = deque(maxlen=0)
        self.set_delay(delay_steps)
        self.sensors = Sensors() if sensors is None else sensors
        self.sensing = not self.sensors.exact  #: False: the measured state is the true one
        self.q_m, self.qdot_m = self.sensors.measure(self.q, self.qdot)

    @classmethod
    def from_config(cls, config: PlantConfig) -> Plant:
        return cls(config.true_model(), config.initial_position, config.initial_velocity,
                   config.dt, config.delta_p_limit, config.delay_steps,
                   time_constant=config.pressure_time_constant,
                   sensors=Sensors.from_config(config))

    def set_model(self, model: Model | BatchModel) -> None:
        """Replace the true plant between steps (e.g. a change of ``uncertainty``)."""
        self.model = model
        self._acceleration = model.acceleration

    @property
    def t_ns(self) -> int:
        return self.k * self.dt_ns

    @property
    def t(self) -> float:
        return seconds(self.k * self.dt_ns)

    def set_delay(self, steps: int) -> None:
        """Resize the delay line to ``steps`` commands in flight, keeping the newest."""
        require(isinstance(steps, int) and steps >= 0, "command_delay", steps,
                "must be a whole number of steps >= 0")
        kept = list(self._line)[-steps:] if steps else []
        self._line = deque([0.0] * (steps - len(kept)) + kept, maxlen=steps)
        self.delay_steps = steps

    @staticmethod
    def accepts(delta_p: float) -> bool:
        """Whether ΔP [kPa] is a usable command: finite and within ±PLAUSIBLE_DELTA_P."""
        return -PLAUSIBLE_DELTA_P <= delta_p <= PLAUSIBLE_DELTA_P  # False for NaN and ±inf too

    def step(self, delta_p: FloatOrArray) -> None:
        """Advance one step with the command ΔP [kPa] (see the class docstring)."""
        delta_p = self._refuse_bad(delta_p)
        if self.delay_steps:
            line = self._line
            delayed = line[0]
            line.append(delta_p)
            delta_p = delayed
        self.commanded = delta_p
        if self.limit:
            delta_p = self._saturate(delta_p)
        self.applied = delta_p
        if self.time_constant:
            self.q, self.qdot, self.pressure = rk4_lag_step(
                self._acceleration, self.q, self.qdot, self.pressure, delta_p,
                self.time_constant, self.dt)
        else:
            self.q, self.qdot = rk4_step(self._acceleration, self.q, self.qdot, delta_p, self.dt)
        self.k += 1
        self._check_state()
        if self.sensing:
            self.q_m, self.qdot_m = self.sensors.measure(self.q, self.qdot)
        else:
            self.q_m, self.qdot_m = self.q, self.qdot

    def set_sensors(self, resolution: float, position_noise: float,
                    velocity_noise: float) -> None:
        """Change the encoder step and the noise stds from the next measured state on (the
        generator goes on with its stream).
        """
        values = (finite("position_resolution", resolution, low=0.0),
                  finite("position_noise", position_noise, low=0.0),
                  finite("velocity_noise", velocity_noise, low=0.0))  # all or none
        sensors = self.sensors
        sensors.resolution, sensors.position_noise, sensors.velocity_noise = values
        self.sensing = not sensors.exact

    @property
    def acting(self):
        """ΔP_a [kPa] the muscles make now: the lagged pressure, or without a lag the command
        held over the step just ended (0 before the first).
        """
        return self.pressure if self.time_constant else self.applied

    @property
    def saturated(self):
        """Whether the clip at ``limit`` changed the command of the step just ended."""
        return self.applied != self.commanded

    def pressures(self) -> tuple:
        """(P_b, P_t) [kPa] = (P0b − ΔP_a, P0t + ΔP_a), eq. 8-9 as corrected in docs/paper.md,
        with Table 2's P0b = P0t = 400 kPa (both presets).
        """
        acting = self.acting
        return TABLE_2.P0b - acting, TABLE_2.P0t + acting

    def _check_state(self) -> None:
        q_bound, qdot_bound = STATE_BOUND
        if not (-q_bound <= self.q <= q_bound and -qdot_bound <= self.qdot <= qdot_bound):
            raise StateOutOfRange(
                f"the state left the physical range at t = {self.t:g} s: q = {self.q:g} rad, "
                f"q̇ = {self.qdot:g} rad/s (bounds ±{q_bound:g}, ±{qdot_bound:g})")

    def _refuse_bad(self, delta_p: FloatOrArray) -> FloatOrArray:
        """The command, or the last good one in place of a refused one (counted)."""
        # One plant's float here; BatchPlant overrides this for its arrays.
        if self.accepts(delta_p):  # type: ignore[arg-type]
            self.last_good = delta_p
            return delta_p
        self.rejected += 1
        return self.last_good

    def _saturate(self, delta_p: FloatOrArray) -> FloatOrArray:
        limit = self.limit
        if -limit <= delta_p <= limit:
            return delta_p
        return limit if delta_p > 0.0 else -limit

    def hold_safe(self) -> None:
        """Enter the safe state at once: drop the commands in flight and forget the last good
        one; the caller then steps with ΔP = 0 (both muscles at their initial pressure).
        """
        self._line = deque([0.0] * self.delay_steps, maxlen=self.delay_steps)
        self.last_good = 0.0

    @property
    def torque(self) -> FloatOrArray:
        """τ [N·m] at the current state with the ΔP acting now (eq. 1-2)."""
        # A Model is given one plant's floats, a BatchModel the arrays of a BatchPlant.
        return self.model.torque(self.q, self.qdot, self.acting)  # type: ignore[arg-type]


class BatchPlant(Plant):
    """R true plants advanced at once, one per Monte Carlo run, through the very input path
    of :class:`Plant` (refusal, delay, saturation, lag, RK4, sensors); only the element-wise
    operations differ. ``q``, ``qdot``, ``applied``, ``last_good``, ``rejected``, ``pressure``,
    ``q_m`` and ``qdot_m`` are arrays of R.

    Parameters
    ----------
    model : BatchModel
        The R true models.
    runs : int
        R.
    q0 : float
        q(0), the initial angle [rad] of every run.
    qdot0 : float
        q̇(0), the initial angular velocity [rad/s] of every run.
    dt : float
        The step [s], at least 1 ns.
    limit : float
        The saturation |ΔP| ≤ ``limit`` [kPa]; 0 = no limit (the paper).
    delay_steps : int
        The transport delay of ΔP in steps of dt; 0 = none (the paper).
    time_constant : float
        τ [s] of the pressure lag dΔP_a/dt = (ΔP_c − ΔP_a)/τ; 0 = no lag (the paper).
    sensors : BatchSensors, optional
        What measures the R runs' ``q_m`` and ``qdot_m``; None = exact (the true states).
    """

    def __init__(self, model: BatchModel, runs: int, q0: float = 1.0, qdot0: float = 0.0,
                 dt: float = 0.001, limit: float = 0.0, delay_steps: int = 0, *,
                 time_constant: float = 0.0, sensors: BatchSensors | None = None) -> None:
        super().__init__(model, q0, qdot0, dt, limit, delay_steps, time_constant=time_constant,
                         sensors=BatchSensors(runs) if sensors is None else sensors)
        self.q = np.full(runs, self.q)
        self.qdot = np.full(runs, self.qdot)
        self.rejected = np.zeros(runs, dtype=int)
        self.last_good = np.zeros(runs)
        self.pressure = np.zeros(runs)
        # Plant measured the initial state once already (one draw of R pairs); as arrays:
        self.q_m = np.full(runs, self.q_m)
        self.qdot_m = np.full(runs, self.qdot_m)

    # A batch needs its factors too: no caller makes a Plant or a BatchPlant from a config
    # without knowing which of the two it makes.
    @classmethod
    def from_config(  # type: ignore[override]
            cls, config: PlantConfig, factors: np.ndarray) -> BatchPlant:
        """R plants whose δ_i are the nominal preset's times ``factors[i, run]``."""
        factors = np.asarray(factors, dtype=float)
        runs = factors.shape[1]
        sensors = BatchSensors(runs, config.position_resolution, config.position_noise,
                               config.velocity_noise, config.noise_seed)
        return cls(BatchModel(preset(config.model), factors), runs,
                   config.initial_position, config.initial_velocity, config.dt,
                   config.delta_p_limit, config.delay_steps,
                   time_constant=config.pressure_time_constant, sensors=sensors)

    def _refuse_bad(self, delta_p: FloatOrArray) -> FloatOrArray:
        ok = np.abs(delta_p) <= PLAUSIBLE_DELTA_P  # False for NaN and ±inf too
        self.rejected += ~ok
        self.last_good = np.where(ok, delta_p, self.last_good)
        return self.last_good

    def _saturate(self, delta_p: FloatOrArray) -> FloatOrArray:
        return np.clip(delta_p, -self.limit, self.limit)

    def _check_state(self) -> None:
        """Not here: one diverged run of a Monte Carlo batch shows in its own metrics."""
