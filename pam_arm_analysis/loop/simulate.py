"""The closed loop offline: plant, reference and controller stepped in one loop. No ROS here.

:func:`simulate` calls exactly what the three nodes call (``Plant.step``, the trajectory,
``SlidingModeController.update``) in the order lockstep runs them: the ΔP for step k is
computed from the state and the reference at t_k, then held over [t_k, t_k + dt]. A
lockstep run of the node graph therefore gives the same floats. The controller sees what
the plant's sensors measure (``Plant.q_m``, ``Plant.qdot_m``), as the controller node sees
``joint_states``; the traces keep the truth beside it.

:func:`simulate_batch` runs R parameter sets at once on numpy arrays (Monte Carlo): the same
model, law and RK4 code, with the metrics accumulated on the fly instead of full traces.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_common.simtime import seconds
from pam_arm_control.controller import SlidingModeController, make_controller
from pam_arm_reference.trajectories import make_reference
from pam_arm_sim.model import BatchModel, preset
from pam_arm_sim.plant import BatchPlant, Plant

__all__ = ["Run", "simulate", "simulate_batch", "BatchResult", "draw_factors"]

#: Signals of a :class:`Run`, each an array over the controlled steps k = 0..N-1.
SIGNALS = ("t", "q", "qdot", "tau", "q_d", "qdot_d", "qddot_d",
           "e", "e_dot", "s", "u_eq", "u_sw", "delta_p", "applied",
           "q_measured", "qdot_measured", "acting")


@dataclass
class Run:
    """Traces of one run over the controlled steps k = 0..N-1 (arrays of N floats).

    t [s]; q, q_d, e [rad]; qdot, qdot_d, e_dot, s [rad/s]; qddot_d, u_eq, u_sw [rad/s²];
    tau [N·m] at t_k with the ΔP acting then (as in the plant's JointState); delta_p [kPa] the
    controller's command for step k; applied [kPa] what the plant held over step k (after
    delay and saturation). q and qdot are the true state; q_measured, qdot_measured what the
    sensors made of it (``joint_states``, what the controller saw: e, e_dot and s are the
    controller's); acting [kPa] the ΔP_a the muscles made at t_k (``plant_state``'s
    ``delta_p_applied``). Runs read back from a bag may lack the last three (None).
    """

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    tau: np.ndarray
    q_d: np.ndarray
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    e: np.ndarray
    e_dot: np.ndarray
    s: np.ndarray
    u_eq: np.ndarray
    u_sw: np.ndarray
    delta_p: np.ndarray
    applied: np.ndarray
    q_measured: np.ndarray = field(default=None)
    qdot_measured: np.ndarray = field(default=None)
    acting: np.ndarray = field(default=None)
    law: np.ndarray = field(default=None)  #: the law's index in names.LAWS, per step
    #: the super-twisting integral z [rad/s²] after step k's update (0 for the CSMC): how far
    #: it winds up while the actuator saturates (``controller_state``'s ``sta_z``)
    integral: np.ndarray = field(default=None)
    parameters: dict = field(default_factory=dict)  #: node → ROS parameters of the run
    #: whether q and qdot are the true state (False: a bag without ``plant_state``, where
    #: they are what the sensors measured)
    truth: bool = True
    saturated: np.ndarray = field(default=None)  #: 1 where the valves clipped ΔP (plant_state)
    #: the muscle pressures P_b, P_t [kPa] at t_k, shape (N, 2) (plant_state)
    pressures: np.ndarray = field(default=None)
    #: the spans of log time [s] a damaged chunk of the bag took with it (first, last)
    lost: tuple = ()

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0


def simulate(scenario: Scenario, steps: int | None = None,
             progress: Callable[[int, int], None] | None = None,
             on_step: Callable[[int, SlidingModeController, Plant], None] | None = None) -> Run:
    """Run the closed loop of ``scenario`` for ``steps`` steps (default: its duration).

    Parameters
    ----------
    scenario : Scenario
        The plant, reference and controller parameters of the run.
    steps : int, optional
        Steps of dt to run; None = the plant's ``duration``.
    progress : callable, optional
        ``progress(k, steps)``, every 1000 steps.
    on_step : callable, optional
        ``on_step(k, controller, plant)``, before each step: e.g. to swap the law mid-run as
        a parameter change would.
    """
    cfg = scenario
    n = cfg.plant.steps if steps is None else steps
    if n <= 0:
        raise ValueError(f"steps = {n}: give a duration > 0 or a number of steps")
    plant = Plant.from_config(cfg.plant)
    reference = make_reference(cfg.reference)
    controller = make_controller(cfg.controller, preset(cfg.controller.model))
    dt, dt_ns = plant.dt, plant.dt_ns
    out = {name: [0.0] * n for name in SIGNALS if name != "tau"}
    law = [0] * n
    integral = [0.0] * n
    t_, q_, qdot_ = out["t"], out["q"], out["qdot"]
    qd_, qdd_, qddd_ = out["q_d"], out["qdot_d"], out["qddot_d"]
    e_, ed_, s_, ueq_, usw_, dp_, ap_ = (out[k] for k in
                                         ("e", "e_dot", "s", "u_eq", "u_sw", "delta_p", "applied"))
    qm_, qdm_, act_ = out["q_measured"], out["qdot_measured"], out["acting"]
    # Without sensors or lag these traces follow from the others (after the loop): the
    # paper's loop then does no more per step than before the rig existed. An on_step hook
    # may change the sensors mid-run: then every trace is recorded.
    sensing = plant.sensing or on_step is not None
    lagging = bool(plant.time_constant)
    update = controller.update
    step_dt = 0.0  # time since the previous control step, as the controller node sees it
    for k in range(n):
        if on_step is not None:
            on_step(k, controller, plant)
        t = seconds(k * dt_ns)
        q_m, qdot_m = plant.q_m, plant.qdot_m
        r, rd, rdd = reference(t)
        e, ed, s, ueq, usw, dp = update(q_m, qdot_m, r, rd, rdd, step_dt)
        step_dt = dt
        t_[k] = t
        q_[k] = q_m
        qdot_[k] = qdot_m
        if sensing:
            q_[k] = plant.q
            qdot_[k] = plant.qdot
            qm_[k] = q_m
            qdm_[k] = qdot_m
        if lagging:
            act_[k] = plant.pressure
        qd_[k] = r
        qdd_[k] = rd
        qddd_[k] = rdd
        e_[k] = e
        ed_[k] = ed
        s_[k] = s
        ueq_[k] = ueq
        usw_[k] = usw
        dp_[k] = dp
        law[k] = controller.law.code
        integral[k] = controller.law.integral
        plant.step(dp)
        ap_[k] = plant.applied
        if progress is not None and k % 1000 == 0:
            progress(k, n)
    if progress is not None:
        progress(n, n)
    arrays = _traces(out, plant, sensing, lagging)
    return Run(**arrays, law=np.asarray(law, dtype=np.int8), integral=np.asarray(integral),
               parameters=cfg.parameters())


def _traces(out: dict, plant: Plant, sensing: bool, lagging: bool) -> dict:
    """The arrays of :func:`simulate`'s lists, with the traces the loop left out."""
    arrays = {name: np.asarray(values) for name, values in out.items()}
    if not sensing:
        arrays["q_measured"], arrays["qdot_measured"] = arrays["q"], arrays["qdot"]
    if not lagging:  # the ΔP held over the step just ended, 0 before the first
        arrays["acting"] = np.concatenate(([0.0], arrays["applied"][:-1]))
    # τ at t_k with the ΔP acting then, as the plant node publishes it; on arrays after the
    # loop, since nothing in the loop needs it.
    arrays["tau"] = BatchModel(plant.model, np.ones((8, 1))).torque(arrays["q"], arrays["qdot"],
                                                                    arrays["acting"])
    return arrays


@dataclass
class BatchResult:
    """Per-run metrics of a Monte Carlo batch, each an array of R values.

    factors : (8, R) the δ_i scale of each run; rms_error, max_error [rad] of the true
    q − q_d after ``settle``;
    total_variation [kPa/s] of ΔP; peak_delta_p [kPa]; over_p0 [s] with |ΔP| > P0;
    peak_integral [rad/s²] the largest |z| of the super-twisting integral (its windup).
    """

    factors: np.ndarray
    settle: float
    rms_error: np.ndarray
    max_error: np.ndarray
    total_variation: np.ndarray
    peak_delta_p: np.ndarray
    over_p0: np.ndarray
    peak_integral: np.ndarray = None
    #: with ``every_metric``: each run's :class:`~pam_arm_analysis.loop.metrics.Metrics`, as
    #: ``pam-arm simulate`` computes them from the run's traces
    metrics: tuple = ()

    def summary(self) -> dict:
        """Median, 95th percentile and worst of each metric over the runs."""
        out = {}
        for name in ("rms_error", "max_error", "total_variation", "peak_delta_p", "over_p0"):
            v = getattr(self, name)
            out[name] = {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
                         "max": float(np.max(v))}
        return out


def draw_factors(runs: int, uncertainty: float, seed: int = 0) -> np.ndarray:
    """(8, R) scale factors: each δ_i of each run drawn uniformly within ±uncertainty."""
    rng = np.random.default_rng(seed)
    return 1.0 + uncertainty * rng.uniform(-1.0, 1.0, size=(8, runs))


def simulate_batch(scenario: Scenario, runs: int = 1000, seed: int = 0,
                   factors: np.ndarray | None = None, settle: float = metrics.SETTLE,
                   p0: float = metrics.P0, steps: int | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   every_metric: bool = False) -> BatchResult:
    """R closed loops at once, each with its own true plant, for Monte Carlo studies.

    Each run's δ_i is the plant's nominal δ_i times ``factors[i, run]`` (by default drawn
    within ±``plant.uncertainty`` from ``seed``); the controller cancels the f0 of its own
    ``model``, as in :func:`simulate`. The commands go through the plant's own input path
    (:class:`~pam_arm_sim.plant.BatchPlant`: refusal, delay, saturation, lag); the controller
    sees the measured state, the errors are scored on the true one.

    Parameters
    ----------
    scenario : Scenario
        The parameters every run shares; ``plant.uncertainty`` bounds the drawn factors.
    runs : int
        R, the number of runs (ignored when ``factors`` is given).
    seed : int
        Seed of the drawn factors.
    factors : numpy.ndarray, optional
        Shape (8, R): each run's scale of the eight δ_i of eq. 15; None = drawn within
        ±``plant.uncertainty`` from ``seed``.
    settle : float
        Start [s] of the window the errors are scored on.
    p0 : float
        P0 [kPa], the initial muscle pressure ``over_p0`` counts |ΔP| against (Table 2: 400).
    steps : int, optional
        Steps of dt to run; None = the plant's ``duration``.
    progress : callable, optional
        ``progress(k, steps)``, every 1000 steps.
    every_metric : bool
        Also keep the runs' traces (7 arrays of steps × R floats: mind the memory) and return
        each run's full :func:`~pam_arm_analysis.loop.metrics.compute` in ``metrics``.
    """
    cfg = scenario
    n = cfg.plant.steps if steps is None else steps
    if factors is None:
        factors = draw_factors(runs, cfg.plant.uncertainty, seed)
    plant = BatchPlant.from_config(cfg.plant, factors)
    runs = len(plant.q)
    controller = make_controller(cfg.controller,
                                 BatchModel(preset(cfg.controller.model), np.ones((8, 1))))
    reference = make_reference(cfg.reference)
    dt, dt_ns = plant.dt, plant.dt_ns
    sums = _Sums(runs, p0)
    traces = _Traces(n, runs) if every_metric else None
    for k in range(n):
        t = seconds(k * dt_ns)
        r, rd, rdd = reference(t)
        q, qdot, acting = plant.q, plant.qdot, plant.acting  # the truth at t_k
        e, _, s, _, _, dp = controller.update(plant.q_m, plant.qdot_m, r, rd, rdd,
                                              dt if k else 0.0)
        sums.add(plant.q - r if t >= settle else None, dp, controller.law.integral)
        plant.step(dp)
        if traces is not None:
            traces.record(k, t, q, qdot, r, e, s, dp, plant.applied, acting)
        if progress is not None and k % 1000 == 0:
            progress(k, n)
    if progress is not None:
        progress(n, n)
    found = () if traces is None else traces.metrics(cfg.plant.model, factors, settle, p0)
    return sums.result(np.asarray(factors, dtype=float), settle, n * dt, dt, found)


class _Sums:
    """The batch's metrics summed step by step, each an array of R runs."""

    def __init__(self, runs: int, p0: float) -> None:
        self.p0 = p0
        self.sq_err, self.max_err = np.zeros(runs), np.zeros(runs)
        self.tv, self.peak, self.over = np.zeros(runs), np.zeros(runs), np.zeros(runs)
        self.peak_z = np.zeros(runs)
        self.previous = None
        self.settled = 0

    def add(self, error, dp, integral) -> None:
        """One step: its error q − q_d (None before the settled window), ΔP and z."""
        if error is not None:
            abs_e = np.abs(error)
            self.sq_err += abs_e * abs_e
            np.maximum(self.max_err, abs_e, out=self.max_err)
            self.settled += 1
        abs_dp = np.abs(dp)
        np.maximum(self.peak, abs_dp, out=self.peak)
        self.over += abs_dp > self.p0
        np.maximum(self.peak_z, np.abs(integral), out=self.peak_z)
        if self.previous is not None:
            self.tv += np.abs(dp - self.previous)
        self.previous = dp

    def result(self, factors, settle: float, duration: float, dt: float,
               found: tuple) -> BatchResult:
        """The :class:`BatchResult` of the sums over a run of ``duration`` [s]."""
        return BatchResult(
            factors=factors, settle=settle,
            rms_error=np.sqrt(self.sq_err / max(self.settled, 1)), max_error=self.max_err,
            total_variation=self.tv / duration, peak_delta_p=self.peak,
            over_p0=self.over * dt, peak_integral=self.peak_z, metrics=found,
        )


class _Traces:
    """The traces of a batch, step by step, and each run's metrics from them afterwards."""

    def __init__(self, steps: int, runs: int) -> None:
        self.t = np.zeros(steps)
        self.q_d = np.zeros(steps)
        self.signals = {name: np.zeros((steps, runs))
                        for name in ("q", "qdot", "e", "s", "delta_p", "applied", "acting")}

    def record(self, k: int, t, q, qdot, q_d, e, s, delta_p, applied, acting) -> None:
        self.t[k], self.q_d[k] = t, q_d
        for name, value in (("q", q), ("qdot", qdot), ("e", e), ("s", s),
                            ("delta_p", delta_p), ("applied", applied), ("acting", acting)):
            self.signals[name][k] = value

    def metrics(self, model: str, factors: np.ndarray, settle: float, p0: float) -> tuple:
        """Each run's :func:`metrics.compute`, its τ computed as :func:`simulate` does (eq.
        1-2 with the ΔP acting at t_k) with that run's true plant.
        """
        nominal = preset(model)
        sig = self.signals
        out = []
        for j in range(sig["q"].shape[1]):
            true = BatchModel(nominal, np.asarray(factors)[:, [j]])
            tau = true.torque(sig["q"][:, j], sig["qdot"][:, j], sig["acting"][:, j])
            run = Run(t=self.t, q=sig["q"][:, j], qdot=sig["qdot"][:, j], tau=tau,
                      q_d=self.q_d, qdot_d=None, qddot_d=None, e=sig["e"][:, j],
                      e_dot=None, s=sig["s"][:, j], u_eq=None, u_sw=None,
                      delta_p=sig["delta_p"][:, j], applied=sig["applied"][:, j],
                      acting=sig["acting"][:, j])
            out.append(metrics.compute(run, settle=settle, p0=p0))
        return tuple(out)
