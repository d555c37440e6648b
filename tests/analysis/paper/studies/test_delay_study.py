"""The transport delay of ΔP (plant parameter ``command_delay``) and the delay study of the
report (pam_arm_analysis.paper.studies.delay)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.image import imread

from pam_arm import graph
from pam_arm_analysis.formatting import fmt
from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.scenarios import PAPER_SCENARIOS
from pam_arm_analysis.loop.simulate import simulate
from pam_arm_analysis.paper import report, sections
from pam_arm_analysis.paper.studies.delay import figures as delay_figures
from pam_arm_analysis.paper.studies.delay import study as delay_study
from pam_arm_sim.model import preset
from pam_arm_sim.plant import Plant


@pytest.fixture(scope="module")
def study(paper_runs):
    """The study as the report makes it (the table and the boundary search), made once."""
    return delay_study.run(given=paper_runs)


# -- the delay itself -------------------------------------------------------------------------


def test_delay_zero_is_the_undelayed_run_exactly(study, paper_run):
    for scenario in PAPER_SCENARIOS:
        law, profile = scenario.controller.law, scenario.reference.profile
        assert delay_study.scenario(law, profile, 0) == scenario
    # The study's delay-0 runs are simulated from scratch when not given: bit for bit the
    # paper's runs, so the figures of merit are equal, not close.
    fresh = delay_study.run(delays_ms=(0,), limit_ms=10, coarse_ms=10)
    for law in ("csmc", "sta"):
        for profile in ("sines", "steps"):
            p = fresh.point(law, profile, 0)
            assert p == delay_study.measure(paper_run(f"{law}_{profile}"), profile, 0)
            assert p == study.point(law, profile, 0)


@pytest.mark.parametrize("law", ["csmc", "sta"])
def test_delay_shifts_the_applied_command_by_exactly_d_steps(law):
    d = 7
    delayed = simulate(delay_study.scenario(law, "sines", d), steps=3000)
    dp, applied = np.asarray(delayed.delta_p), np.asarray(delayed.applied)
    assert np.all(applied[:d] == 0.0)
    assert np.array_equal(applied[d:], dp[:-d])
    undelayed = simulate(delay_study.scenario(law, "sines", 0), steps=3000)
    assert np.array_equal(undelayed.applied, undelayed.delta_p)
    assert not np.array_equal(delayed.q, undelayed.q)  # and it changes the loop


def test_a_delayed_plant_is_the_undelayed_one_fed_the_shifted_commands():
    rng = np.random.default_rng(3)
    commands = list(rng.uniform(-800.0, 800.0, 500))
    model = preset("paper").perturbed(0.05)
    for d in (1, 2, 5, 10):
        delayed, plain = Plant(model, delay_steps=d), Plant(model)
        for u, shifted in zip(commands, [0.0] * d + commands):
            delayed.step(u)
            plain.step(shifted)
            assert (delayed.q, delayed.qdot, delayed.applied) == (plain.q, plain.qdot,
                                                                  plain.applied)


def test_lockstep_graph_with_a_delay_equals_the_offline_run(context, executor, spin_until):
    steps = 2000
    params = {"pam_arm_sim": {"mode": "lockstep", "duration": steps * 1e-3,
                              "command_delay": 0.005},
              "pam_arm_controller": {"law": "csmc"}}
    nodes = graph.build(context, params)
    for n in nodes:
        executor.add_node(n)
    plant = nodes[-1]
    q = [plant.plant.q]
    inner = plant.plant.step

    def step(delta_p):
        inner(delta_p)
        q.append(plant.plant.q)

    plant.plant.step = step
    assert spin_until(executor, plant.finished.done, timeout=60)
    run = simulate(delay_study.scenario("csmc", "sines", 5), steps=steps)
    assert np.max(np.abs(np.array(q[:steps]) - run.q)) <= 1e-9


# -- the study --------------------------------------------------------------------------------


def test_the_table_has_every_law_profile_and_delay(study):
    assert study.delays_ms == delay_study.DELAYS_MS == (0, 1, 2, 5, 10)
    keys = {(p.law, p.profile, p.delay_ms) for p in study.points}
    assert keys == {(law, profile, d) for law in ("csmc", "sta") for profile in ("sines", "steps")
                    for d in study.delays_ms}
    for p in study.points:
        assert p.finite and all(math.isfinite(x) for x in
                                (p.rms_error, p.max_error, p.total_variation))
        assert math.isnan(p.overshoot_percent) == (p.profile == "sines")


def test_the_boundary_is_where_the_error_first_crosses_the_threshold(study):
    for law in ("csmc", "sta"):
        b = study.boundary[law]
        assert b is not None and max(study.delays_ms) < b <= study.limit_ms, (law, b)
        scanned = {p.delay_ms: p for p in study.scan[law]}
        # Every delay scanned below the boundary tracks; the boundary does not.
        assert all(not p.lost(study.threshold) for d, p in scanned.items() if d < b)
        assert scanned[b].lost(study.threshold)
        assert b - 1 in scanned  # refined to the step
        # Checked again from fresh runs, measured with the metrics module directly.
        for d, lost in ((b - 1, False), (b, True)):
            run = simulate(delay_study.scenario(law, "sines", d))
            rms, _ = metrics.tracking_error(run.t, run.e, metrics.SETTLE)
            assert (rms > study.threshold) == lost, (law, d, rms)


def test_a_run_that_blows_up_counts_as_lost():
    p = delay_study.Point("csmc", "sines", 1, math.nan, math.nan, math.nan, math.nan, math.nan,
                          False)
    assert p.lost()
    ok = delay_study.Point("sta", "sines", 1, 0.01, 0.02, 1.0, 1.0, math.nan, True)
    assert not ok.lost() and ok.lost(threshold=0.005)


@pytest.mark.parametrize("kwargs, message", [
    ({"threshold": 0.0}, r"threshold = 0.0: must be a number > 0"),
    ({"coarse_ms": 0}, r"coarse_ms = 0, limit_ms = 500: must be integers"),
    ({"limit_ms": 5}, r"coarse_ms = 10, limit_ms = 5: must be integers"),
])
def test_bad_study_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        delay_study.run(**kwargs)


def test_a_delay_that_is_not_whole_milliseconds_is_refused():
    with pytest.raises(ValueError, match=r"delay_ms = 1.5: must be an integer >= 0"):
        delay_study.scenario("csmc", "sines", 1.5)


# -- in the report ----------------------------------------------------------------------------


def test_the_report_states_the_table_and_the_boundary(study, tmp_path, paper_runs):
    path = report.reproduce(tmp_path, runs=paper_runs, monte_carlo_runs=0, extras=False,
                            draw=False, sections=[sections.DELAY.made(study)])
    text = path.read_text()
    # The delay section is the last one, after the figures.
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    assert headings[-2:] == ["## Figures", "## A transport delay on the ΔP link"]
    for law, label in (("csmc", "CSMC"), ("sta", "STA")):
        b = study.boundary[law]
        assert f"{label} stops tracking at a delay of {b} ms" in text
        for d in study.delays_ms:
            p, q = study.point(law, "sines", d), study.point(law, "steps", d)
            assert (f"| {label} | {d} | {fmt(p.rms_error * 1e3)} | {fmt(p.max_error * 1e3)} | "
                    f"{fmt(p.total_variation)} | {fmt(p.high_frequency_rms)} |") in text
            assert (f"| {label} | {d} | {fmt(q.rms_error * 1e3)} | {fmt(q.max_error * 1e3)} | "
                    f"{fmt(q.overshoot_percent)} | {fmt(q.total_variation)} |") in text
    assert "![delay study]" not in text  # not drawn
    document = json.loads((tmp_path / "metrics.json").read_text())
    assert document["delay_study"]["boundary_ms"] == study.boundary
    nan_as_null = [{k: (None if isinstance(v, float) and math.isnan(v) else v)
                    for k, v in asdict(p).items()} for p in study.points]
    assert document["delay_study"]["points"] == nan_as_null


def test_no_delay_section_without_delays(tmp_path, paper_runs):
    path = report.reproduce(tmp_path, runs=paper_runs, monte_carlo_runs=0, extras=False,
                            draw=False, sections=())
    assert "transport delay" not in path.read_text()
    assert "delay_study" not in json.loads((tmp_path / "metrics.json").read_text())


def test_the_delay_figure_draws_the_scan_the_table_and_the_longest_delay(study, tmp_path):
    fig = delay_figures.draw(study)
    scan, chattering, error, command = fig.axes
    for i, law in enumerate(("csmc", "sta")):
        searched = [p for p in study.scan[law] if p.delay_ms > 0]
        line = scan.get_lines()[2 * i]  # each law's points, then its boundary
        assert list(line.get_xdata()) == [p.delay_ms for p in searched]
        np.testing.assert_array_equal(line.get_ydata(), [p.rms_error for p in searched])
        assert list(scan.get_lines()[2 * i + 1].get_xdata()) == [study.boundary[law]] * 2
        for j, profile in enumerate(("sines", "steps")):
            tv = chattering.get_lines()[2 * i + j].get_ydata()
            assert list(tv) == [study.point(law, profile, d).total_variation
                                for d in study.delays_ms]
    longest = max(study.delays_ms)
    run = study.traces[f"sta_sines_{longest}ms"]
    sent, applied = command.get_lines()[2:4]  # the STA's command and what the plant applied
    t = np.asarray(sent.get_xdata())
    k = int(np.searchsorted(run.t, t[0]))
    assert t[0] == pytest.approx(50.0) and np.array_equal(sent.get_ydata(),
                                                          run.delta_p[k:k + len(t)])
    # The figure shows the delay: what is applied is the command of `longest` steps before.
    assert np.array_equal(applied.get_ydata(), run.delta_p[k - longest:k - longest + len(t)])
    assert np.array_equal(error.get_lines()[1].get_ydata(), np.maximum(np.abs(run.e), 1e-12))
    # The file is that figure, pixel for pixel.
    assert delay_figures.figures(study, tmp_path) == ["delay_study.png"]
    path = tmp_path / "delay_study.png"
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    saved = np.round(imread(path)[..., :3] * 255).astype(np.uint8)
    assert np.array_equal(saved, np.asarray(canvas.buffer_rgba())[..., :3])
