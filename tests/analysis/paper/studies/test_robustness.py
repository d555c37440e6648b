"""The report's robustness maps (pam_arm_analysis.paper.studies.robustness): cells against
direct simulate calls, eq. 30 on the λ × W map, a text that follows the data, the report."""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import numpy as np
import pytest

pytest.importorskip("pyarrow")

from pam_arm_analysis.loop import metrics  # noqa: E402
from pam_arm_analysis.loop.scenarios import Scenario  # noqa: E402
from pam_arm_analysis.loop.simulate import simulate  # noqa: E402
from pam_arm_analysis.paper import report, sections  # noqa: E402
from pam_arm_analysis.paper.studies.robustness import figures as robustness_figures  # noqa: E402
from pam_arm_analysis.paper.studies.robustness import study as robustness  # noqa: E402
from pam_arm_analysis.paper.studies.robustness import text as robustness_text  # noqa: E402
from pam_arm_analysis.paper.studies.robustness.study import MAPS, SPREAD  # noqa: E402
from pam_arm_analysis.sweeps.sweep_spec import run_generator  # noqa: E402
from pam_arm_sim.model import Model, preset  # noqa: E402

DURATION, SETTLE, DRAWS, SEED = 0.6, 0.2, 2, 5
#: Small grids: the λ × W one spans the eq. 30 curve (λ_min = 5 at W ≈ 0.64, 2.24 at W = 2).
GRIDS = {"sta_gains": ((0.5, 2.0), (1.0, 5.0)),
         "uncertainty_delay": ((0.0, 0.01), (-0.1, 0.2)),
         "lag_encoder": ((0.0, 0.05), (0.0, 2 * math.pi / 256))}


def _small(d):
    xs, ys = GRIDS[d.name]
    return dataclasses.replace(d, x=dataclasses.replace(d.x, values=xs),
                               y=dataclasses.replace(d.y, values=ys))


@pytest.fixture(scope="module")
def lines():
    return []


@pytest.fixture(scope="module")
def rm(lines):
    """The three maps on 2 × 2 grids of 2 draws of 0.6 s, in this process."""
    return robustness.run(tuple(_small(d) for d in MAPS), duration=DURATION, settle=SETTLE,
                          draws=DRAWS, seed=SEED, workers=1, progress=lines.append)


def _model_scaled(factors: np.ndarray) -> Model:
    nominal = preset("paper")
    return Model(positive=tuple(np.asarray(nominal.positive) * factors),
                 negative=tuple(np.asarray(nominal.negative) * factors), b=nominal.b,
                 r=nominal.r)


def _direct(monkeypatch, scenario: Scenario, point: int) -> list[float]:
    """RMS of the true e of each draw of grid point ``point``, each a plain simulate() of its
    own plant."""
    out = []
    for draw in range(DRAWS):
        factors = (1.0 + scenario.plant.uncertainty
                   + SPREAD * run_generator(SEED, point * DRAWS + draw).uniform(-1.0, 1.0, 8))
        monkeypatch.setattr(type(scenario.plant), "true_model",
                            lambda self, f=factors: _model_scaled(f))
        run = simulate(scenario)
        # The true error, q − q_d (the controller's e is of the measured q: the encoder's).
        error = np.asarray(run.q) - np.asarray(run.q_d)
        out.append(metrics.tracking_error(run.t, error, settle=SETTLE)[0])
        monkeypatch.undo()
    return out


@pytest.mark.parametrize("name,law,i,j", [("uncertainty_delay", "csmc", 1, 1),
                                           ("uncertainty_delay", "sta", 0, 1),
                                           ("lag_encoder", "csmc", 1, 1),
                                           ("sta_gains", "sta", 1, 0)])
def test_cells_are_the_median_and_worst_of_direct_simulate_calls(rm, monkeypatch, name, law,
                                                                 i, j):
    d = rm.definition(name)
    params = {"pam_arm_sim": {"duration": DURATION, **d.plant}, "pam_arm_controller": {}}
    for axis, value in ((d.x, d.x.values[j]), (d.y, d.y.values[i])):
        node, _, parameter = axis.key.partition(":")
        params[node][parameter] = value
    scenario = Scenario.paper(law, "sines").with_parameters(
        plant=params["pam_arm_sim"], controller=params["pam_arm_controller"])
    # The sweep's points: the law slowest (when both), then y, then x.
    point = (d.laws.index(law) * 2 + i) * 2 + j
    draws = _direct(monkeypatch, scenario, point)
    m = rm.maps[name][law]
    assert m.runs[i, j] == DRAWS
    assert m.median[i, j] == pytest.approx(np.median(draws), rel=1e-9)
    assert m.worst[i, j] == pytest.approx(max(draws), rel=1e-9)
    assert len({round(float(v), 12) for v in m.median.ravel()}) == 4  # the cells do differ


def test_progress_is_told_per_map(rm, lines):
    done = [line for line in lines if line.endswith(" s") and ": done in " in line]
    assert [line.split(":")[0] for line in done] == [
        f"robustness map {d.name}" for d in MAPS]


def test_the_full_maps_are_valid_sweeps():
    sizes = {d.name: robustness.sweep_spec(d).points for d in MAPS}
    assert sizes == {"sta_gains": 36, "uncertainty_delay": 72, "lag_encoder": 72}
    keys = [k for k, _ in robustness.sweep_spec(MAPS[1]).grid]
    assert keys == [robustness.LAW, MAPS[1].y.key, MAPS[1].x.key]


# -- eq. 30 on the λ × W map ------------------------------------------------------------------

def _lambda_min(w: np.ndarray) -> np.ndarray:
    """Eq. 30 as printed with Φ = 0.5, Γm = 0.9, ΓM = 1.1, written out here."""
    phi, gm, gM = 0.5, 0.9, 1.1
    with np.errstate(divide="ignore"):
        return np.sqrt(4 * phi * gM * (w + phi) / (gm**3 * (w - phi)))


def _value(values, position):
    """A coordinate of a map of two log-spaced cells back to the axis value (cell 0 at 0,
    cell 1 at 1, the half cells beyond them on the same scale)."""
    a, b = np.log(values)
    return np.exp(a + np.asarray(position) * (b - a))


def test_the_eq30_curve_and_line_are_sta_conditions(rm):
    d = rm.definition("sta_gains")
    fig = robustness_figures.draw(rm, "sta_gains")
    assert len(fig.axes) == 3  # median, worst, colour bar
    for ax in fig.axes[:2]:
        lines = {line.get_label(): line for line in ax.get_lines()}
        curve = lines["eq. 30: λ = λ_min(W)"]
        x, y = np.asarray(curve.get_xdata()), np.asarray(curve.get_ydata())
        shown = np.isfinite(y)
        assert shown.sum() > 100
        w, lam = _value(d.x.values, x[shown]), _value(d.y.values, y[shown])
        np.testing.assert_allclose(lam, _lambda_min(w), rtol=1e-9)
        # To the map's edges: half a cell (in log W) beyond W = 2, λ_min(4) below λ = 1.
        assert w.max() == pytest.approx(4.0, rel=1e-9)
        vertical = lines[f"eq. 30: W = Φ/Γm = {0.5 / 0.9:.3f}"]
        assert _value(d.x.values, vertical.get_xdata()[0]) == pytest.approx(0.5 / 0.9)
    np.testing.assert_allclose(robustness.eq30_lambda_min([0.6, 1.0, 5.0]),
                               _lambda_min(np.array([0.6, 1.0, 5.0])), rtol=1e-12)
    assert robustness.eq30_lambda_min([0.5])[0] == math.inf  # W ≤ Φ: no λ will do


def test_each_figure_has_a_panel_per_law_and_statistic(rm, tmp_path):
    written = robustness_figures.figures(rm, tmp_path)
    assert written == [f"robustness_{d.name}.png" for d in MAPS]
    assert sorted(p.name for p in tmp_path.glob("*.png")) == sorted(written)
    fig = robustness_figures.draw(rm, "uncertainty_delay")
    titles = [ax.get_title() for ax in fig.axes[:4]]
    assert titles == ["CSMC, median", "STA, median", "CSMC, worst draw", "STA, worst draw"]
    image = fig.axes[2].get_images()[0]
    np.testing.assert_array_equal(image.get_array(),
                                  rm.maps["uncertainty_delay"]["csmc"].worst * 1e3)


# -- the text follows the data ----------------------------------------------------------------

def _with(rm, name: str, law: str, **arrays):
    """A copy of ``rm`` whose map ``name`` of ``law`` has other cells."""
    other = copy.deepcopy(rm)
    other.maps[name][law] = dataclasses.replace(other.maps[name][law], **arrays)
    return other


def test_the_tracking_counts_and_reach_follow_the_cells(rm):
    d = rm.definition("uncertainty_delay")
    # Every worst draw within the threshold but one, at the longer delay.
    worst = np.array([[1e-3, 1e-3], [1e-3, 1.0]])
    some = _with(rm, d.name, "csmc", worst=worst, median=worst / 2)
    text = robustness_text.tracking_sentence(some, d)
    assert text.startswith("The CSMC tracks in 3 of 4 cells, its median RMS e from 0.500 mrad")
    assert "to 500 mrad (command delay = 10 ms, uncertainty = +20 %)" in text
    assert robustness_text.reach(some, d, "csmc") == (
        "the CSMC tracks at every uncertainty of the map up to command delay = 0 ms, not at 10 ms")
    every = _with(rm, d.name, "csmc", worst=np.full((2, 2), 1e-3))
    assert robustness_text.reach(every, d, "csmc") == (
        "the CSMC tracks at every uncertainty and command delay of the map")
    assert "tracks in 4 of 4 cells" in robustness_text.tracking_sentence(every, d)
    none = _with(rm, d.name, "csmc", worst=np.array([[1.0, 1e-3], [1e-3, 1e-3]]))
    assert robustness_text.reach(none, d, "csmc") == (
        "the CSMC fails at some uncertainty of the map already at command delay = 0 ms")
    diverged = _with(rm, d.name, "csmc", worst=np.array([[np.nan, 1e-3], [1e-3, 1e-3]]))
    assert "3 of 4 cells, 1 with a run that is not finite" in robustness_text.tracking_sentence(
        diverged, d)


def test_the_bands_at_either_end_of_x_follow_the_cells(rm):
    d = rm.definition("uncertainty_delay")
    some = _with(_with(rm, d.name, "csmc", worst=np.array([[1.0, 1.0], [1e-3, 1.0]])),
                 d.name, "sta", worst=np.full((2, 2), 1e-3))
    assert robustness_text.band_sentence(some, d) == (
        "At command delay = 0 ms the CSMC tracks only at uncertainty = +20 %, the STA at every "
        "uncertainty; at command delay = 10 ms the CSMC tracks at no uncertainty, the STA at "
        "every uncertainty.")
    # A map whose first column fails for a law states the bands, else the reach.
    text = " ".join(robustness_text.markdown(some))
    assert "the CSMC tracks only at uncertainty = +20 %" in text
    assert "of the map up to" not in text
    both = _with(some, d.name, "csmc", worst=np.array([[1e-3, 1.0], [1e-3, 1.0]]))
    text = " ".join(robustness_text.markdown(both))
    assert ("The CSMC tracks at every uncertainty of the map up to command delay = 0 ms, not "
            "at 10 ms; the STA tracks at every uncertainty and command delay of the map.") in text


def test_the_rows_that_track_whatever_w_follow_the_cells(rm):
    d = rm.definition("sta_gains")
    low = _with(rm, d.name, "sta", worst=np.array([[1.0, 1e-3], [1e-3, 1e-3]]))
    assert robustness_text.rows_sentence(low, d, "sta") == (
        "Every cell with λ ≥ 5 tracks, whatever W; at λ = 1 some do not.")
    high = _with(rm, d.name, "sta", worst=np.array([[1e-3, 1e-3], [1e-3, 1.0]]))
    assert robustness_text.rows_sentence(high, d, "sta") == (
        "Even at λ = 5 the STA fails at some W.")
    every = _with(rm, d.name, "sta", worst=np.full((2, 2), 1e-3))
    assert robustness_text.rows_sentence(every, d, "sta") == (
        "Every cell tracks, whatever W and λ.")


def test_the_comparison_follows_the_medians(rm):
    d = rm.definition("lag_encoder")
    low, high = np.full((2, 2), 2.0**-14), np.full((2, 2), 2.0**-8)
    sta_better = _with(_with(rm, d.name, "csmc", median=high), d.name, "sta", median=low)
    assert robustness_text.comparison_sentence(sta_better, d) == (
        "The STA's median RMS e is below the CSMC's in 4 of 4 cells; over the cells, the "
        "CSMC's is ×64.0 the STA's at the median.")
    csmc_better = _with(_with(rm, d.name, "csmc", median=low), d.name, "sta", median=high)
    assert "below the CSMC's in 0 of 4 cells" in robustness_text.comparison_sentence(
        csmc_better, d)


def test_the_eq30_sentence_counts_the_cells_that_meet_it(rm):
    d = rm.definition("sta_gains")
    ws, lams = np.meshgrid(d.x.values, d.y.values)
    holds = (ws > 0.5 / 0.9) & (lams >= _lambda_min(ws))
    assert holds.tolist() == [[False, False], [False, True]]  # λ = 5 at W = 2 only
    tracking = _with(rm, d.name, "sta", worst=np.array([[1e-3, 1.0], [1e-3, 1e-3]]))
    text = robustness_text.eq30_sentence(tracking, d)
    assert "holds in 1 of 4 cells" in text
    assert "1 of which track; 2 of the 3 cells that break it track anyway" in text
    assert "the paper's" not in text  # λ = 2, W = 1 is not on this grid
    paper = dataclasses.replace(d, x=dataclasses.replace(d.x, values=(1.0, 2.0)),
                                y=dataclasses.replace(d.y, values=(2.0, 5.0)))
    tracking.definitions = (paper,) + tracking.definitions[1:]
    assert ("the paper's λ = 2, W = 1 does not track (worst draw 1000 mrad)"
            in robustness_text.eq30_sentence(_with(tracking, d.name, "sta",
                                                   worst=np.array([[1.0, 1.0], [1.0, 1.0]])),
                                             paper))


def test_the_sensitivity_names_the_axis_that_moves_the_error_more(rm):
    d = rm.definition("sta_gains")
    along_x = _with(rm, d.name, "sta", median=np.array([[2.0**-16, 2.0**-10]] * 2))
    assert robustness_text.sensitivity_sentence(along_x, d, "sta").endswith(
        "by up to ×64.0 across the W values, at a fixed W by up to ×1.00 across the λ values: "
        "W matters more.")
    along_y = _with(rm, d.name, "sta", median=np.array([[1e-5, 1e-5], [1e-3, 1e-3]]))
    assert robustness_text.sensitivity_sentence(along_y, d, "sta").endswith("λ matters more.")


def test_the_section_states_the_settings_and_shows_the_figures(rm):
    text = "\n".join(robustness_text.markdown(rm, ["robustness_sta_gains.png", "other.png"]))
    assert text.startswith("## Robustness maps\n")
    assert (f"The sines of eq. 32 run for {DURATION:g} s instead of the paper's 100 s, to fit "
            "the demo's time") in text
    assert [line for line in text.splitlines() if line.startswith("###")] == [
        f"### {d.title}" for d in MAPS]
    assert text.count("![") == 1 and "![STA gains λ × W](robustness_sta_gains.png)" in text
    runs = (1 + 2 + 2) * 4 * DRAWS  # the STA's map, two of both laws: 2 × 2 cells each
    assert f"seed {SEED}, {runs} runs in " in text


# -- in the report ----------------------------------------------------------------------------

def test_the_report_carries_the_maps_section_and_cells(rm, tmp_path, paper_runs):
    # Not drawn (the paper's figures take long): each_figure_... draws the maps.
    path = report.reproduce(tmp_path, runs=paper_runs, monte_carlo_runs=0, extras=False,
                            draw=False, sections=[sections.MAPS.made(rm)])
    text = path.read_text()
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    assert headings[-2:] == ["## Figures", "## Robustness maps"]
    assert "\n".join(robustness_text.markdown(rm)) in text
    assert not list(tmp_path.glob("*.png"))
    document = json.loads((tmp_path / "metrics.json").read_text())
    saved = document["robustness_maps"]
    assert saved["draws"] == DRAWS and saved["seed"] == SEED and saved["metric"] == "rms_error"
    cells = saved["maps"]["uncertainty_delay"]["laws"]["sta"]
    m = rm.maps["uncertainty_delay"]["sta"]
    assert cells["median"] == m.median.tolist() and cells["worst"] == m.worst.tolist()
    assert saved["maps"]["uncertainty_delay"]["xs"] == list(GRIDS["uncertainty_delay"][0])
    # W = 0.5 = Φ: no λ meets eq. 30 (inf, which JSON writes as null).
    assert saved["maps"]["sta_gains"]["eq30"] == {
        "W_min": pytest.approx(0.5 / 0.9), "lambda_min": [None, pytest.approx(_lambda_min(2.0))]}


def test_no_maps_section_without_maps(tmp_path, paper_runs):
    path = report.reproduce(tmp_path, runs=paper_runs, monte_carlo_runs=0, extras=False,
                            draw=False, sections=())
    assert "Robustness maps" not in path.read_text()
    assert "robustness_maps" not in json.loads((tmp_path / "metrics.json").read_text())


def test_without_pyarrow_the_maps_say_what_they_need(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pyarrow" else real(name, *a))
    with pytest.raises(ImportError, match=r"install pam-arm\[sweep\], or leave the maps out"):
        robustness.run(progress=pytest.fail)  # nothing runs, nothing is told
