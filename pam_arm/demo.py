"""``pam-arm demo`` (what ``make demo`` runs): the paper's four runs through the node graph in
lockstep, each recorded into a bag, and the report computed from those bags.

    <output>/csmc_sines/ sta_sines/ csmc_steps/ sta_steps/   the four bags (regenerated)
    <output>/sample/                                          a 5 s run with a step, kept small
    <output>/report/                                          report.md, metrics.json, figures
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

from pam_arm_analysis.loop.scenarios import PAPER_SCENARIOS, Scenario

__all__ = ["demo", "SAMPLE"]

#: The committed sample: the STA on a 50° → 150° step at 2 s, 5 s in all.
SAMPLE = Scenario.paper("sta", "steps").with_parameters(
    plant={"duration": 5.0}, reference={"steps.times": (0.0, 2.0)})


def _record(scenario: Scenario, bag: Path, processes: bool) -> int:
    from pam_arm import graph
    from pam_arm_common.ros.process import run

    if bag.exists():
        if not (bag / "metadata.yaml").exists():
            raise SystemExit(f"error: {bag} exists and is not a bag; move it away first")
        shutil.rmtree(bag)  # a bag of an earlier demo: regenerated, as the README says
    params = scenario.parameters()
    if processes:
        return graph.run_processes(graph.commands(params, record=bag))
    return run(lambda context: graph.build(context, params, record=bag))


def demo(output: Path, processes: bool = False) -> int:
    """Run, record and report; returns the exit code."""
    from pam_arm_analysis.loop.runs import read_run
    from pam_arm_analysis.paper.report import reproduce
    from pam_arm_common.isolation import claim_domain

    if "ROS_DOMAIN_ID" not in os.environ:
        print(f"demo: on ROS domain {claim_domain()} (set ROS_DOMAIN_ID to choose one)")
    output.mkdir(parents=True, exist_ok=True)
    runs = {}
    for scenario in (*PAPER_SCENARIOS, SAMPLE):
        name = scenario.name if scenario is not SAMPLE else "sample"
        bag = output / name
        print(f"demo: {name}: {scenario.plant.duration:g} s of sim time, lockstep, "
              f"recording into {bag}", flush=True)
        start = time.monotonic()
        code = _record(scenario, bag, processes)
        if code:
            print(f"demo: {name} failed (exit code {code})")
            return code
        print(f"demo: {name} done in {time.monotonic() - start:.1f} s", flush=True)
        if scenario is not SAMPLE:
            runs[name] = read_run(bag)
    report = reproduce(output / "report", runs=runs, progress=lambda line: print(line, flush=True))
    print(f"demo: report in {report}")
    return 0
