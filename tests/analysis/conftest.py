"""The paper's four runs, simulated once per test process and shared by the test modules
that check claims on them (each run is deterministic, so sharing changes nothing)."""

from __future__ import annotations

import functools

import pytest

from pam_arm_analysis.loop.scenarios import PAPER_SCENARIOS
from pam_arm_analysis.loop.simulate import Run, simulate

SCENARIOS = {scenario.name: scenario for scenario in PAPER_SCENARIOS}


@functools.cache
def paper_run(name: str) -> Run:
    """``csmc_sines``, ``sta_sines`` (100 s) or ``csmc_steps``, ``sta_steps`` (60 s)."""
    return simulate(SCENARIOS[name])


@pytest.fixture(name="paper_run", scope="session")
def _paper_run_fixture():
    """:func:`paper_run`: ``paper_run("sta_steps")`` → that run, simulated once."""
    return paper_run


@pytest.fixture(scope="session")
def paper_runs() -> dict[str, Run]:
    """The four runs by name (simulated once, with :func:`paper_run`)."""
    return {name: paper_run(name) for name in SCENARIOS}
