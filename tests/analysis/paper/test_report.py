"""The paper's reproduction (pam_arm_analysis.paper.report): the report folder, its verdicts and
what its figures draw."""

from __future__ import annotations

import dataclasses
import inspect
import json
import math

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.image import imread

from pam_arm_analysis.formatting import DEG, fmt
from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.metrics import P0
from pam_arm_analysis.paper import figures, report, sections
from pam_arm_analysis.paper import study as studies
from pam_arm_analysis.paper.claims import CLAIMS, claims

FIGURES = ["fig04_09_angle_sines", "fig05_10_velocity_sines", "fig06_11_delta_p_sines",
           "fig07_12_torque_sines", "fig13_19_angle_steps", "fig14_20_velocity_steps",
           "fig15_21_delta_p_steps", "fig16_22_torque_steps", "fig17_23_phase_steps",
           "fig18_24_surface_steps", "extra_gains", "monte_carlo"]
#: matplotlib's first colour, that of q, ΔP and s in the figures.
C0 = np.array([31, 119, 180])


def _refuse(constant: str):
    raise ValueError(f"metrics.json holds {constant}, which is not JSON")


@pytest.fixture(scope="module")
def folder(tmp_path_factory, paper_runs):
    """One report from the shared paper runs, with the extra runs and a tiny Monte Carlo."""
    out = tmp_path_factory.mktemp("report")
    lines = []
    path = report.reproduce(out, runs=paper_runs, progress=lines.append, monte_carlo_runs=3,
                            monte_carlo_duration=2.0,
                            sections=())  # the side studies: tests/analysis/paper/studies
    assert path == out / "report.md"
    assert "drawing the figures" in lines
    assert lines[-1].startswith(f"report written to {path} in ")
    return out


@pytest.fixture(scope="module")
def st(paper_runs):
    """The study the report of ``folder`` rests on, made the same way."""
    return studies.study(paper_runs, monte_carlo_runs=3, monte_carlo_duration=2.0)


def _lines(ax) -> dict:
    """The labelled lines of an axes, by label."""
    return {line.get_label(): line for line in ax.get_lines()}


def _window(run, start: float, length: float) -> slice:
    t = np.asarray(run.t)
    return slice(int(np.searchsorted(t, start)), int(np.searchsorted(t, start + length)))


def _pixels(fig) -> np.ndarray:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3]


def test_report_folder_holds_the_report_the_metrics_and_the_figures(folder):
    names = {p.name for p in folder.iterdir()}
    assert names == {"report.md", "metrics.json"} | {f"{stem}.png" for stem in FIGURES}
    text = (folder / "report.md").read_text()
    # Every figure is shown, in the order they are drawn.
    shown = [line for line in text.splitlines() if line.startswith("![")]
    assert shown == [f"![{stem}]({stem}.png)" for stem in FIGURES]


def test_report_sections_come_in_order(folder):
    text = (folder / "report.md").read_text()
    headings = [line for line in text.splitlines() if line.startswith("#")]
    assert headings == ["# The paper reproduced", "## Settings", "## Metrics",
                        headings[3], "## Monte Carlo", "## Eq. 30 and what the loop does anyway",
                        "## Departures from the printed paper", "## Figures"]
    document = json.loads((folder / "metrics.json").read_text())
    verdicts = [c["verdict"] for c in document["claims"]]
    assert headings[3] == (f"## Claims of the paper ({verdicts.count('holds')} of "
                           f"{len(verdicts)} hold)")


def test_the_claims_table_is_the_claims_of_metrics_json(folder):
    text = (folder / "report.md").read_text()
    document = json.loads((folder / "metrics.json").read_text())
    for c in document["claims"]:
        row = " | ".join(cell.replace("|", "\\|") for cell in
                         (c["where"], c["claim"], c["ours"], f"**{c['verdict']}**", c["why"]))
        assert f"| {row} |" in text


def test_metrics_json_is_strict_json_with_units(folder):
    document = json.loads((folder / "metrics.json").read_text(), parse_constant=_refuse)
    assert set(document["scenarios"]) == {*studies.NAMES, studies.K2, *studies.STA_BOUND}
    assert {n: s["source"] for n, s in document["scenarios"].items()} == {
        **{n: "given" for n in studies.NAMES},
        **{n: "simulated" for n in (studies.K2, *studies.STA_BOUND)}}
    csmc = document["scenarios"]["csmc_steps"]
    assert csmc["metrics"]["units"]["peak_delta_p"] == "kPa"
    assert set(document["monte_carlo"]) == {"csmc", "sta"}
    assert all(mc["runs"] == 3 and "rms_error" not in mc
               for mc in document["monte_carlo"].values())


def test_report_states_the_reaching_times_that_the_metrics_give(folder, paper_runs):
    text = (folder / "report.md").read_text()
    runs = paper_runs
    for name in ("csmc_steps", "sta_steps"):
        (step,) = [s for s in metrics.compute(runs[name]).steps if s.time == 20.0]
        # The run's row of the metrics table (the eq. 30 table, later, has one too).
        row = next(line for line in text.splitlines() if line.startswith(f"| {name} |"))
        assert (f"20.0 s: {fmt(step.reaching_time)} / {fmt(step.surface_settling_time)}"
                in row)
    document = json.loads((folder / "metrics.json").read_text())
    saved = document["scenarios"]["csmc_steps"]["metrics"]["steps"][1]
    assert saved["time"] == 20.0
    assert 2.5 < saved["reaching_time"] < 2.7  # docs/paper.md: ≈ 2.6 s with λ = 1


def test_verdicts(folder):
    document = json.loads((folder / "metrics.json").read_text())
    by_where: dict = {}
    for c in document["claims"]:
        by_where.setdefault(c["where"], []).append(c["verdict"])
    for where in ("Fig. 4", "Figs. 5-7", "Fig. 9", "Figs. 10-12", "Abstract, §5", "Fig. 18",
                  "eq. 28, §3", "§3"):
        assert by_where[where] == ["holds"], where
    assert by_where["Fig. 13"] == by_where["Fig. 19"] == ["does not hold"]  # no high overshoot
    assert by_where["Fig. 17"] == ["does not hold", "holds"]  # e(0) = 0.127; slides on s = 0
    assert by_where["Fig. 24"] == ["partly"]  # STA reaches first, settles 0.4 s after CSMC
    # λ = 2 breaks eq. 30 as printed, the loop converges anyway, W > Φ/Γm only for Φ = 0.5.
    assert by_where["eq. 30, §3"] == ["does not hold", "holds", "partly"]
    assert by_where["Figs. 6, 11, 15, 21; docs/paper.md"] == ["does not hold"]  # |ΔP| beyond P0
    assert by_where["Abstract"] == ["holds"]  # the Monte Carlo comparison
    assert len(document["claims"]) == len(CLAIMS)
    assert document["eq30"]["lambda_squared_min"] == pytest.approx(9.0535, abs=5e-5)
    assert document["eq30"]["extra_gain"] == 3.01
    disturbance = document["disturbance"]
    assert max(d["max_abs"] for d in disturbance.values()) < 1.0  # eq. 28 with k = 1
    # φ = dΔf/dt exceeds the paper's assumed Φ = 0.5 on every run, by less than 4×.
    assert all(0.5 < d["phi"] < 2.0 for d in disturbance.values())


def test_claims_that_need_the_extra_runs_or_the_monte_carlo_are_left_out_without_them(paper_runs):
    bare = studies.study(paper_runs, extras=False, monte_carlo_runs=0)
    found = claims(bare)
    assert len(found) == len(CLAIMS) - 2
    assert [c.where for c in found].count("§3") == 0  # k = 2 needs its run
    assert "Abstract" not in [c.where for c in found]  # the Monte Carlo row
    assert "with λ = 3.01" not in next(c.ours for c in found
                                       if c.claim == "(what the loop does anyway with λ = 2)")


def test_unknown_run_names_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"runs: unknown name\(s\) csmc_ramp: must be among "):
        report.reproduce(tmp_path, runs={"csmc_ramp": None}, monte_carlo_runs=0, draw=False)


def test_bad_monte_carlo_size_is_refused(tmp_path, paper_runs):
    with pytest.raises(ValueError, match=r"monte_carlo_runs = -1: must be an integer >= 0"):
        report.reproduce(tmp_path, runs=paper_runs, monte_carlo_runs=-1, draw=False,
                         extras=False)


def test_runs_without_parameters_as_from_a_bag_give_the_same_claims(paper_runs):
    # A run read back from a bag may carry no parameters: the defaults of the paper apply,
    # so every number and verdict is the same.
    runs = paper_runs
    bare = {name: dataclasses.replace(run, parameters={}) for name, run in runs.items()}
    with_parameters = studies.study(runs, extras=False, monte_carlo_runs=0)
    without = studies.study(bare, extras=False, monte_carlo_runs=0)
    assert set(without.sources.values()) == {"given"}
    assert without.disturbance == with_parameters.disturbance
    assert claims(without) == claims(with_parameters)


# -- what the figures draw --------------------------------------------------------------------


def test_the_figures_are_drawn_in_the_report_order(st, paper_runs):
    assert list(figures.draw(st)) == FIGURES
    bare = studies.study(paper_runs, extras=False, monte_carlo_runs=0)
    assert list(figures.draw(bare)) == FIGURES[:-2]


def test_the_angle_figure_draws_q_and_q_d_of_each_law(st):
    fig = figures.draw(st)["fig04_09_angle_sines"]
    top_left, top_right, bottom_left, _ = fig.axes
    for ax, name, title in ((top_left, "csmc_sines", "CSMC"), (top_right, "sta_sines", "STA")):
        run, lines = st.runs[name], _lines(ax)
        assert ax.get_title() == title
        assert np.array_equal(lines["q"].get_xdata(), run.t)
        assert np.array_equal(lines["q"].get_ydata(), np.asarray(run.q) * DEG)
        assert np.array_equal(lines["q_d"].get_ydata(), np.asarray(run.q_d) * DEG)
    (error,) = [line for line in bottom_left.get_lines() if len(line.get_xdata()) > 2]
    assert np.array_equal(error.get_ydata(),
                          np.maximum(np.abs(st.runs["csmc_sines"].e), 1e-12))


def test_the_reports_png_is_the_drawn_figure_with_q_where_the_run_puts_it(st, folder):
    fig = figures.draw(st)["fig04_09_angle_sines"]
    drawn = _pixels(fig)
    saved = imread(folder / "fig04_09_angle_sines.png")[..., :3]
    saved = np.round(saved * 255).astype(np.uint8)
    assert np.array_equal(saved, drawn)
    run, ax = st.runs["csmc_sines"], fig.axes[0]
    height = saved.shape[0]
    for t in (30.0, 60.0, 90.0):
        k = int(np.searchsorted(run.t, t))
        x, y = ax.transData.transform((run.t[k], run.q[k] * DEG))
        row, col = height - int(round(y)), int(round(x))
        patch = saved[row - 2:row + 3, col - 2:col + 3].reshape(-1, 3).astype(int)
        assert np.min(np.max(np.abs(patch - C0), axis=1)) <= 40, (t, patch)


def test_the_zoomed_delta_p_shows_the_window_and_p0(st):
    fig = figures.draw(st)["fig06_11_delta_p_sines"]
    top, _, zoom, _ = fig.axes
    run = st.runs["csmc_sines"]
    (whole,) = [line for line in top.get_lines() if line.get_label() == "ΔP"]
    assert np.array_equal(whole.get_ydata(), run.delta_p)
    limits = sorted(line.get_ydata()[0] for line in top.get_lines() if line is not whole)
    assert limits == [-P0, P0]
    (window,) = zoom.get_lines()
    t = np.asarray(window.get_xdata())
    assert t[0] == pytest.approx(50.0) and 50.19 < t[-1] < 50.2
    k = int(np.searchsorted(run.t, 50.0))
    assert np.array_equal(window.get_ydata(), run.delta_p[k:k + len(t)])


def test_the_phase_plane_draws_e_against_e_dot_and_the_surface(st):
    fig = figures.draw(st)["fig17_23_phase_steps"]
    for ax, name in ((fig.axes[0], "csmc_steps"), (fig.axes[1], "sta_steps")):
        run, lines = st.runs[name], _lines(ax)
        assert np.array_equal(lines["(e, ė)"].get_xdata(), run.e)
        assert np.array_equal(lines["(e, ė)"].get_ydata(), run.e_dot)
        (surface,) = [line for label, line in lines.items() if label.startswith("s = 0")]
        x, y = surface.get_xdata(), surface.get_ydata()
        assert np.allclose(y, -1.0 * x)  # λ = 1
        assert lines["t = 0"].get_xydata().tolist() == [[run.e[0], run.e_dot[0]]]


def test_the_surface_figure_marks_each_reaching_and_settling(st):
    fig = figures.draw(st)["fig18_24_surface_steps"]
    log_axes = fig.axes[2]  # CSMC, |s| on a log scale
    m = st.metrics["csmc_steps"]
    marked = sorted(line.get_xdata()[0] for line in log_axes.get_lines()
                    if len(line.get_xdata()) == 2 and line.get_xdata()[0] == line.get_xdata()[1])
    expected = sorted(t for s in m.steps for t in (s.time + s.reaching_time,
                                                   s.time + s.surface_settling_time)
                      if not math.isnan(t))
    assert marked == pytest.approx(expected)


def test_the_side_figures_draw_the_extra_runs_and_every_monte_carlo_run(st):
    drawn = figures.draw(st)
    left, right = drawn["extra_gains"].axes
    k1, k2 = left.get_lines()
    w = _window(st.runs["csmc_sines"], 50.0, 0.1)
    assert np.array_equal(k1.get_ydata(), st.runs["csmc_sines"].delta_p[w])
    assert np.array_equal(k2.get_ydata(), st.runs[studies.K2].delta_p[w])
    assert f"{fmt(st.metrics[studies.K2].total_variation)} kPa/s" in k2.get_label()
    paper, bound, csmc = right.get_lines()[:3]
    w = _window(st.runs["sta_steps"], 19.5, 6.0)
    for line, name in ((paper, "sta_steps"), (bound, studies.STA_BOUND[1]),
                       (csmc, "csmc_steps")):
        assert np.array_equal(line.get_ydata(), st.runs[name].s[w]), name
    for ax in drawn["monte_carlo"].axes:
        # One histogram per law, every one of its 3 runs in a bin.
        counts = {c.patches[0].get_label(): sum(bar.get_height() for bar in c)
                  for c in ax.containers}
        assert counts == {"CSMC": 3, "STA": 3}


# -- the side studies as sections -------------------------------------------------------------

class _Made:
    """A side study's result, as small as one can be."""

    def to_dict(self) -> dict:
        return {"made": 1.5}


def test_the_report_takes_its_side_studies_as_a_list_of_sections(tmp_path, paper_runs):
    seen = []

    def run(study, progress):
        seen.append(sorted(study.metrics))
        return _Made()

    def text(name):
        return lambda result, pictures: [f"## {name}", "", f"figures: {list(pictures)}", ""]

    first = sections.Section("first", run, text("First"), lambda result, folder: ["a.png"])
    second = sections.Section("second", lambda study, progress: pytest.fail("made already"),
                              text("Second"), lambda result, folder: [])
    path = report.reproduce(tmp_path, runs=paper_runs, monte_carlo_runs=0, extras=False,
                            draw=False, sections=[first, second.made(_Made())])
    text_ = path.read_text()
    headings = [line for line in text_.splitlines() if line.startswith("## ")]
    assert headings[-3:] == ["## Figures", "## First", "## Second"]
    assert text_.count("figures: []") == 2  # not drawn: no figure files to show
    assert seen == [sorted(paper_runs)]  # run once, given the report's own study
    document = json.loads((tmp_path / "metrics.json").read_text())
    assert list(document)[-2:] == ["first", "second"]
    assert document["first"] == document["second"] == {"made": 1.5}


def test_the_side_studies_are_the_delay_the_maps_and_the_rig_in_that_order():
    assert [s.key for s in sections.STUDIES] == ["delay_study", "robustness_maps", "rig_study"]
    signature = inspect.signature(report.reproduce).parameters
    assert signature["sections"].default is sections.STUDIES
    assert not {"delays", "maps", "rig"} & set(signature)
