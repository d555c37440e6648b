"""Offline speed of the closed loop: prints figures, asserts nothing (not a test).

Measures, on the paper's sines scenario (eq. 32, 100 s, dt = 1 ms, 100 000 steps):

1. one run of :func:`pam_arm_analysis.loop.simulate.simulate` per law, in steps per second;
2. the same run built with python-control (``control.nlsys`` as a discrete-time system with
   ``dt`` and ``control.input_output_response``), whose update function is our own code
   (``Plant.step`` after ``SlidingModeController.update``), so that the ratio measures the
   machinery around the arithmetic and not the arithmetic;
3. a Monte Carlo batch (:func:`pam_arm_analysis.loop.simulate.simulate_batch`) of 1000 runs per law,
   in run-steps per second and wall time;
4. one run per rig level (:data:`pam_arm_analysis.loop.scenarios.RIG_LEVELS`: ideal; limit 400 kPa;
   + 20 ms pressure lag; + 12-bit encoder and noise) per law (CSMC, STA, ASTA), the
   controller knowing the rig (:data:`~pam_arm_analysis.loop.scenarios.RIG_CONTROLLER`: the limit
   with its conditioned integral; the differentiator with the encoder), in steps per second
   and as a ratio to the paper's plant and controller measured in the same run.

Targets (issue 2): single run >= 250k steps/s and >= 3x python-control; 1000 runs of the
100 s scenario in under 30 s. Issue 10: every rig level >= 150k steps/s and >= 0.5x the
ideal plant. Run: ``.venv/bin/python benchmarks/offline.py`` (``--rig`` for part 4 alone).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from pam_arm_analysis.loop.scenarios import RIG_CONTROLLER, RIG_LEVELS, Scenario
from pam_arm_analysis.loop.simulate import simulate, simulate_batch
from pam_arm_common.names import LAWS, PAPER_LAWS
from pam_arm_common.simtime import seconds
from pam_arm_control.controller import make_controller
from pam_arm_reference.trajectories import make_reference
from pam_arm_sim.model import preset
from pam_arm_sim.plant import Plant

SINGLE_TARGET = 250_000  # steps/s
RATIO_TARGET = 3.0  # simulate / python-control
BATCH_TARGET = 30.0  # s for 1000 runs of 100 s
RIG_TARGET = 150_000  # steps/s of one run at every rig level
RIG_RATIO_TARGET = 0.5  # rig level / ideal plant


def _best(repeat: int, work):
    """The shortest wall time of ``repeat`` calls of ``work()``, and the last result: the
    least disturbed by the other processes of a shared machine."""
    best, result = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        result = work()
        best = min(best, time.perf_counter() - start)
    return best, result


def python_control_run(scenario: Scenario):
    """The closed loop of ``scenario`` as a python-control discrete-time system.

    The state (q, q̇) goes through python-control at every step; the update function puts it
    into our Plant, asks our controller for ΔP at t_k and steps the plant, exactly as
    :func:`simulate` does. The STA's integral stays in the controller object, which is right
    because input_output_response calls the update function once per step, in order.

    Returns
    -------
    (q, q̇) at the end [rad, rad/s], to check that both loops computed the same floats.
    """
    import control

    cfg = scenario
    n = cfg.plant.steps
    plant = Plant.from_config(cfg.plant)
    reference = make_reference(cfg.reference)
    controller = make_controller(cfg.controller, preset(cfg.controller.model))
    dt = plant.dt
    update = controller.update

    def updfcn(t, x, u, params):
        plant.q, plant.qdot = x[0], x[1]
        r, rd, rdd = reference(t)
        dp = update(plant.q, plant.qdot, r, rd, rdd, dt)[5]
        plant.step(dp)
        return (plant.q, plant.qdot)

    system = control.nlsys(updfcn, None, inputs=0, states=2, outputs=2, dt=dt,
                           name="pam_arm")
    # The same time stamps as simulate (integer nanoseconds), so the references agree.
    timepts = np.array([seconds(k * plant.dt_ns) for k in range(n)])
    response = control.input_output_response(
        system, timepts, 0.0, [cfg.plant.initial_position, cfg.plant.initial_velocity])
    del response
    return plant.q, plant.qdot


def _verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def rig_levels(repeat: int) -> None:
    """Part 4: one run of the paper's sines per rig level and law, best of ``repeat``; the
    runs take turns within each repetition, so that a change of the machine's load falls on
    all of them and the ratios stay fair. At each level the controller knows the rig
    (:data:`RIG_CONTROLLER`: its limit and conditioned integral, then the differentiator);
    the ratio is to the paper's plant and controller (the ideal level with the paper's CSMC
    or STA; for the ASTA, the paper's STA) measured in the same repetitions."""
    print(f"\n{'rig level':24}{'wall [s]':>10}{'steps/s':>12}   targets: >= "
          f"{RIG_TARGET / 1e3:.0f}k steps/s, >= {RIG_RATIO_TARGET:g}x the paper's")
    scenarios = {(law, level): Scenario.paper(law, "sines").with_parameters(
                     plant=RIG_LEVELS[level], controller=RIG_CONTROLLER[level])
                 for law in LAWS for level in RIG_LEVELS}
    best = dict.fromkeys(scenarios, float("inf"))
    for _ in range(repeat):
        for key, scenario in scenarios.items():
            wall, _ = _best(1, lambda s=scenario: simulate(s))
            best[key] = min(best[key], wall)
    for (law, level), scenario in scenarios.items():
        paper = (law if law in PAPER_LAWS else "sta", "ideal")
        rate = scenario.plant.steps / best[(law, level)]
        ratio = rate / (scenarios[paper].plant.steps / best[paper])
        print(f"  {level:8} {law:5}         {best[(law, level)]:10.3f}{rate / 1e3:11.0f}k   "
              f"{ratio:.2f}x the paper's {paper[0]}: "
              f"{_verdict(rate >= RIG_TARGET and ratio >= RIG_RATIO_TARGET)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000, help="Monte Carlo runs (default 1000)")
    parser.add_argument("--repeat", type=int, default=3,
                        help="repetitions of each single run, the best counts (default 3)")
    parser.add_argument("--rig", action="store_true", help="only the rig levels (part 4)")
    args = parser.parse_args()
    if args.rig:
        print(f"pam-arm offline benchmark, rig levels: Python {platform.python_version()}, "
              f"load average {os.getloadavg()[0]:.2f} at the start")
        rig_levels(args.repeat)
        return

    import control

    cpus = os.cpu_count()
    load = os.getloadavg()[0]
    print(f"pam-arm offline benchmark: Python {platform.python_version()}, numpy "
          f"{np.__version__}, python-control {control.__version__}, {cpus} CPUs, load "
          f"average {load:.2f} at the start" + (" (busy machine: figures are low)"
                                                if load > 0.5 * cpus else ""))
    scenarios = {law: Scenario.paper(law, "sines") for law in ("csmc", "sta")}
    n = scenarios["csmc"].plant.steps
    print(f"scenario: the paper's sines (eq. 32), {n * scenarios['csmc'].plant.dt:g} s, "
          f"dt = {scenarios['csmc'].plant.dt * 1e3:g} ms, {n} steps; best of {args.repeat}\n")

    print(f"{'':24}{'wall [s]':>10}{'steps/s':>12}   target")
    ours, theirs = {}, {}
    for law, scenario in scenarios.items():
        wall, run = _best(args.repeat, lambda s=scenario: simulate(s))
        ours[law] = (wall, run)
        rate = n / wall
        print(f"  simulate, {law:5}         {wall:10.3f}{rate / 1e3:11.0f}k   >= "
              f"{SINGLE_TARGET / 1e3:.0f}k steps/s: {_verdict(rate >= SINGLE_TARGET)}")
    for law, scenario in scenarios.items():
        wall, final = _best(args.repeat, lambda s=scenario: python_control_run(s))
        theirs[law] = wall
        run = ours[law][1]
        # The last recorded state is at t_{N−1}; the plant ends one step later, so compare
        # with a run one step longer.
        check = simulate(scenario, steps=n + 1)
        same = (final[0] == check.q[-1] and final[1] == check.qdot[-1])
        del run
        print(f"  python-control, {law:5}   {wall:10.3f}{n / wall / 1e3:11.0f}k   "
              f"(same floats as simulate: {'yes' if same else 'NO'})")
    for law in scenarios:
        ratio = theirs[law] / ours[law][0]
        print(f"  ratio simulate / python-control, {law}: {ratio:.2f}x   >= "
              f"{RATIO_TARGET:g}x: {_verdict(ratio >= RATIO_TARGET)}")

    print(f"\n{'':24}{'wall [s]':>10}{'run-steps/s':>14}   target")
    for law, scenario in scenarios.items():
        start = time.perf_counter()
        simulate_batch(scenario, runs=args.runs, seed=0)
        wall = time.perf_counter() - start
        scaled = wall * 1000 / args.runs
        note = "" if args.runs == 1000 else f" (scaled to 1000 runs: {scaled:.1f} s)"
        print(f"  batch {args.runs} runs, {law:5} {wall:10.2f}{args.runs * n / wall / 1e6:13.2f}M"
              f"   < {BATCH_TARGET:g} s for 1000 runs: {_verdict(scaled < BATCH_TARGET)}{note}")
    rig_levels(args.repeat)


if __name__ == "__main__":
    main()
