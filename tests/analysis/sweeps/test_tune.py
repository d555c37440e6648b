"""Gain tuning (pam_arm_analysis.sweeps.tune, ``pam-arm tune``): the optimum of a brute-force
grid of direct simulate calls found; the same result on 1 and 2 workers; the paper's row = a
sweep of the same draws; every spec error refused naming its key; tuned.yaml loads into a
controller."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

pq = pytest.importorskip("pyarrow.parquet")
pytest.importorskip("scipy")

from pam_arm_analysis.loop import metrics  # noqa: E402
from pam_arm_analysis.loop.simulate import Scenario, simulate  # noqa: E402
from pam_arm_analysis.sweeps.errors import OutputError, SpecError  # noqa: E402
from pam_arm_analysis.sweeps.sweep import sweep  # noqa: E402
from pam_arm_analysis.sweeps.sweep_spec import parse as parse_sweep  # noqa: E402
from pam_arm_analysis.sweeps.tune import PAPER_GENERATION, tune  # noqa: E402
from pam_arm_analysis.sweeps.tune_output import FRONT_TABLE, PARAMS, REPORT, TABLE, pareto_front  # noqa: E402
from pam_arm_analysis.sweeps.tune_spec import parse  # noqa: E402
from pam_arm_control.node import ControllerNode  # noqa: E402
from pam_arm_reference.trajectories import ReferenceConfig  # noqa: E402
from pam_arm_sim.plant import PlantConfig  # noqa: E402

SLOPE, GAIN = "pam_arm_controller:surface_slope", "pam_arm_controller:sta.gain"
#: Two gains of the STA on 0.3 s of the steps, two draws, a budget of 6 × 4 candidates.
SPEC = {
    "scenario": {"profile": "steps", "duration": 0.3, "settle": 0.1},
    # wait_for: [] is a parameter ROS cannot type: tuned.yaml must leave it out.
    "base": {"pam_arm_controller": {"law": "sta", "wait_for": []}},
    "tune": {SLOPE: [0.5, 30.0], GAIN: [0.0, 5.0]},
    "draws": 2, "spread": 0.05, "seed": 5,
    "cost": {"weights": {"rms_error": 1000.0, "total_variation": 0.001}, "worst": 0.5},
    "optimizer": {"maxiter": 3, "popsize": 3, "tol": 0.0},
}
FILES = (TABLE, FRONT_TABLE, PARAMS, REPORT)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """The tuning of SPEC on one worker (this process): (result, output folder)."""
    output = tmp_path_factory.mktemp("tuned") / "out"
    return tune(parse(SPEC), output, workers=1, progress=False), output


# -- the optimum ------------------------------------------------------------------------------

def _rms(surface_slope: float) -> float:
    plant = PlantConfig(mode="lockstep", duration=0.3)
    scenario = Scenario(plant=plant, reference=ReferenceConfig(profile="steps")).with_parameters(
        controller={"law": "sta", "surface_slope": surface_slope})
    return metrics.compute(simulate(scenario), settle=0.1).rms_error


def test_the_tuner_finds_the_minimum_of_a_brute_force_grid_of_simulate_calls(tmp_path):
    # RMS e of the STA against λ on this short step has one minimum inside [0.5, 30]
    # (near λ = 8: a slower surface tracks worse, a faster one overshoots).
    spec = {**SPEC, "tune": {SLOPE: [0.5, 30.0]}, "draws": 0, "spread": 0.0,
            "cost": {"weights": {"rms_error": 1.0}},
            "optimizer": {"maxiter": 12, "popsize": 8, "tol": 0.0}}
    result = tune(parse(spec), tmp_path / "out", workers=1, progress=False)
    grid = np.arange(0.5, 30.0 + 1e-9, 0.25)
    costs = np.array([_rms(float(g)) for g in grid])
    best = int(np.argmin(costs))
    assert 0 < best < len(grid) - 1  # inside the bounds: the optimizer has to find it
    found = result.best[SLOPE]
    assert abs(found - grid[best]) <= 0.25
    assert result.best["cost"] <= costs[best] + 1e-7
    # Without draws a candidate is one simulate run: its row holds that run's floats.
    assert result.best["rms_error_mean"] == result.best["rms_error_worst"] == _rms(found)
    assert len(result.rows) == 1 + 8 * 13  # the paper's gains, then the whole budget


def test_the_same_spec_gives_the_same_files_on_one_and_two_workers(tuned, tmp_path):
    one, folder = tuned
    two = tune(parse(SPEC), tmp_path / "two", workers=2, progress=False)
    for name in FILES:
        assert (tmp_path / "two" / name).read_bytes() == (folder / name).read_bytes(), name
    assert two.rows == one.rows


def test_a_dask_local_cluster_gives_the_same_files(tuned, tmp_path):
    distributed = pytest.importorskip("distributed")
    _, folder = tuned
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        tune(parse(SPEC), tmp_path / "dask", client=client, progress=False)
    for name in FILES[1:]:
        assert (tmp_path / "dask" / name).read_bytes() == (folder / name).read_bytes(), name
    # The table's metadata names the engine's versions (dask, distributed) too.
    table = pq.read_table(tmp_path / "dask" / TABLE)
    assert table.to_pydict() == pq.read_table(folder / TABLE).to_pydict()
    assert b"distributed" in table.schema.metadata[b"pam_arm.tune.versions"]


def test_the_table_holds_every_candidate_the_paper_first_and_the_least_cost_chosen(tuned):
    result, folder = tuned
    table = pq.read_table(folder / TABLE)
    rows = table.to_pydict()
    population = 6  # popsize 3 × 2 gains
    assert rows["evaluation"] == list(range(1 + population * 4))
    assert rows["generation"] == [PAPER_GENERATION] + [g for g in range(4)
                                                       for _ in range(population)]
    # The paper's gains (the schema's defaults), and the first member of the first population.
    assert (rows[SLOPE][0], rows[GAIN][0]) == (1.0, 2.0) == (rows[SLOPE][1], rows[GAIN][1])
    assert rows["cost"][1] == rows["cost"][0]
    chosen = rows["chosen"].index(True)
    assert rows["chosen"].count(True) == 1
    assert rows["cost"][chosen] == min(rows["cost"][1:]) <= rows["cost"][0]
    for i in (0, chosen):
        mix = {s: 1000.0 * rows[f"rms_error_{s}"][i] + 0.001 * rows[f"total_variation_{s}"][i]
               for s in ("mean", "worst")}
        assert rows["cost_mean"][i] == pytest.approx(mix["mean"], rel=1e-12)
        assert rows["cost"][i] == pytest.approx(0.5 * mix["mean"] + 0.5 * mix["worst"],
                                                rel=1e-12)
    stored = yaml.safe_load(table.schema.metadata[b"pam_arm.tune.spec"])
    assert stored == parse(SPEC).to_dict() and stored["tune"][SLOPE] == [0.5, 30.0]
    report = (folder / REPORT).read_text()
    assert "| pam_arm_controller:sta.gain | [0, 5] | 2.000 |" in report


def test_the_paper_row_is_the_mean_and_worst_of_a_sweep_of_the_same_draws(tuned, tmp_path):
    result, _ = tuned
    raw = {k: copy.deepcopy(v) for k, v in SPEC.items() if k not in ("tune", "cost", "optimizer")}
    raw.update(metrics="batch", grid={SLOPE: [1.0], GAIN: [2.0]})
    runs = pq.read_table(sweep(parse_sweep(raw), tmp_path / "sweep", workers=1,
                               progress=False)).to_pydict()
    for metric in ("rms_error", "total_variation", "over_p0"):
        assert result.paper[f"{metric}_mean"] == np.mean(runs[metric])
        assert result.paper[f"{metric}_worst"] == np.max(runs[metric])
    assert runs["factor_1"][0] != runs["factor_1"][1]  # two draws, two plants


def test_the_pareto_front_keeps_what_nothing_beats_on_both():
    x = [3.0, 1.0, 2.0, 2.0, 4.0, np.nan, 1.0, 0.5]
    y = [1.0, 3.0, 2.0, 2.5, 0.5, 0.1, 3.0, 9.0]
    assert pareto_front(x, y) == [7, 1, 2, 0, 4]


def test_the_front_table_and_the_parameters_file(tuned):
    result, folder = tuned
    lines = (folder / FRONT_TABLE).read_text().splitlines()
    assert lines[0] == f"evaluation,{SLOPE},{GAIN},rms_error,total_variation,cost,chosen"
    rms = [float(line.split(",")[3]) for line in lines[1:]]
    tv = [float(line.split(",")[4]) for line in lines[1:]]
    assert rms == sorted(rms) and tv == sorted(tv, reverse=True) and len(rms) >= 1
    assert any(line.endswith(",True") for line in lines[1:])  # the least cost is on the front
    params = yaml.safe_load((folder / PARAMS).read_text())
    assert params == {"pam_arm_controller": {"ros__parameters": {
        "law": "sta", "surface_slope": result.best[SLOPE], "sta.gain": result.best[GAIN]}}}


def test_the_parameters_file_loads_into_a_controller_node(tuned, context, executor,
                                                          remote_parameters):
    from rclpy.node import Node

    result, folder = tuned
    node = ControllerNode(context=context,
                          cli_args=["--ros-args", "--params-file", str(folder / PARAMS)])
    user = Node("tune_reader", context=context)
    executor.add_node(node)
    executor.add_node(user)
    got = remote_parameters(user, "pam_arm_controller").get(
        ["law", "surface_slope", "sta.gain", "sta.integral_gain"])
    assert got == ["sta", result.best[SLOPE], result.best[GAIN], 1.0]
    assert node.params.config.sta_gain == result.best[GAIN]


def test_an_output_that_holds_anything_is_refused_before_anything_runs(tmp_path):
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not an empty folder"):
        tune(parse(SPEC), tmp_path / "busy", workers=1, progress=False)
    assert [p.name for p in (tmp_path / "busy").iterdir()] == ["notes.txt"]


# -- spec errors ------------------------------------------------------------------------------

def _with(path: str, value):
    """SPEC with the key at ``path`` (``/`` between levels) set to ``value``, or removed
    for ``...``."""
    spec = copy.deepcopy(SPEC)
    *parents, last = path.split("/")
    where = spec
    for key in parents:
        where = where.setdefault(key, {})
    if value is ...:
        del where[last]
    else:
        where[last] = value
    return spec


BAD_SPECS = [
    (_with("grid", {SLOPE: [1.0]}), "grid: unknown key"),
    (_with("tune", ...), "tune: empty"),
    (_with("tune", {}), "tune: empty"),
    (_with("tune/sta.gain", [0.0, 1.0]), "tune: sta.gain: write node:parameter"),
    (_with("tune/pam_arm_sim:uncertainty", [0.0, 0.1]),
     "tune: pam_arm_sim:uncertainty: only pam_arm_controller's parameters"),
    (_with("tune/pam_arm_controller:stiffness", [0.0, 1.0]),
     "tune: pam_arm_controller:stiffness: unknown parameter"),
    (_with("tune/pam_arm_controller:model", ["paper", "physical"]),
     "tune: pam_arm_controller:model: a string parameter"),
    (_with("tune/pam_arm_controller:law", [0.0, 1.0]),
     "tune: pam_arm_controller:law: a string parameter"),
    (_with("base/pam_arm_controller/sta.gain", 2.0),
     "tune: pam_arm_controller:sta.gain: also set in base"),
    (_with(f"tune/{GAIN}", [1.0]), f"tune: {GAIN} = .* must be \\[low, high\\]"),
    (_with(f"tune/{GAIN}", 1.0), f"tune: {GAIN} = .* must be \\[low, high\\]"),
    (_with(f"tune/{GAIN}", [3.0, 1.0]), f"tune: {GAIN} = .* low must be less than high"),
    (_with(f"tune/{GAIN}", [-1.0, 1.0]), f"tune: {GAIN}\\[0\\]: sta.gain = -1.0"),
    (_with(f"tune/{SLOPE}", [0.0, 1.0]), f"tune: {SLOPE}\\[0\\]: surface_slope = 0.0"),
    (_with("tune/pam_arm_controller:sta.exponent", [0.1, 0.9]),
     "tune: pam_arm_controller:sta.exponent\\[1\\]"),
    (_with("tune/pam_arm_controller:csmc.gain", [0.5, 2.0]),
     "tune: pam_arm_controller:csmc.gain: a gain of law csmc, but the runs use law sta"),
    (_with("tune/pam_arm_controller:asta.mu", [0.001, 0.1]),
     "tune: pam_arm_controller:asta.mu: a gain of law asta, but the runs use law sta"),
    (_with(f"tune/{GAIN}", [0.0, "x"]), f"tune: {GAIN}\\[1\\]"),
    (_with("cost/weights/rms_error", -1.0), "cost.weights.rms_error = -1.0: must be >= 0"),
    (_with("cost/weights/rms_error", "a lot"), "cost.weights.rms_error = 'a lot'"),
    (_with("cost/weights/speed", 1.0), "cost.weights.speed: not a metric"),
    (_with("cost/weights/high_frequency_rms", 1.0),
     "cost.weights.high_frequency_rms: not a metric of metrics: batch"),
    (_with("cost/weights", {"rms_error": 0.0}), "cost.weights: no weight > 0"),
    (_with("cost/weights", [1.0]), "cost.weights = .* must be a mapping"),
    (_with("cost/worst", 1.5), "cost.worst = 1.5"),
    (_with("cost/mean", 0.5), "cost.mean: unknown key"),
    (_with("optimizer/maxiter", 0), "optimizer.maxiter = 0"),
    (_with("optimizer/popsize", 2.5), "optimizer.popsize = 2.5"),
    (_with("optimizer/tol", -0.1), "optimizer.tol = -0.1"),
    (_with("optimizer/mutation", 2.0), "optimizer.mutation = 2.0"),
    (_with("optimizer/mutation", [1.0, 0.5]), "optimizer.mutation = .* low must not be above"),
    (_with("optimizer/mutation", [0.5]), "optimizer.mutation = .* a number or \\[low, high\\]"),
    (_with("optimizer/mutation", [0.5, 2.5]), "optimizer.mutation\\[1\\] = 2.5"),
    (_with("optimizer/recombination", 1.5), "optimizer.recombination = 1.5"),
    (_with("optimizer/strategy", "best2bin"), "optimizer.strategy: unknown key"),
    (_with("optimizer", 20), "optimizer = 20: must be a mapping"),
    # the keys a tune spec shares with a sweep, checked by the sweep's own code
    (_with("scenario/profile", "ramp"), "scenario.profile"),
    (_with("draws", -1), "draws"),
    (_with("draws", 0), "spread: .* draws nothing"),
    (_with("metrics", "some"), "metrics = 'some'"),
    (_with("base/pam_arm_controller/gain", 1.0), "base.pam_arm_controller.gain: unknown"),
    (_with("base/pam_arm_sim", {"duration": 0.0}), "base: duration = 0.0"),
    (_with("scenario/settle", 0.3), "base: scenario.settle = 0.3"),
    ([1, 2], "spec = \\[1, 2\\]: must be a mapping"),
    # a budget that cannot finish, with the rule said
    (_with("optimizer", {"maxiter": 10**9, "popsize": 10**6}),
     "optimizer: maxiter = 1000000000, popsize = 1000000: a budget of 2e\\+15 candidates .* "
     "cannot finish: a tuning plans at most 1e\\+06 candidates and 1e\\+09 candidate-steps"),
    ({**SPEC, "scenario": {"profile": "steps", "duration": 1000.0},  # too many steps
      "optimizer": {"maxiter": 100, "popsize": 10}},
     "optimizer: .* 2.02e\\+03 candidates .* of 1000000 steps each cannot finish"),
]


@pytest.mark.parametrize("raw,message", BAD_SPECS, ids=[m for _, m in BAD_SPECS])
def test_a_bad_tune_spec_is_refused_naming_the_key(raw, message):
    with pytest.raises(SpecError, match=f"^{message}"):
        parse(raw)


def test_a_bound_the_closed_loop_cannot_run_is_refused_before_anything_is_written(tmp_path):
    # At sta.gain = 1e308 the controller's ΔP overflows: no finite cost to compare with.
    spec = parse({**SPEC, "tune": {GAIN: [0.0, 1.0e308]}})
    with pytest.raises(SpecError, match=f"^tune: {GAIN}: the high bound gives no finite cost "
                       r"\(sta.gain = 1e\+308: cost nan; a run diverged or a number "
                       r"overflowed\): each "
                       "bound, the other gains at the paper's, must be gains the closed loop "
                       "can run"):
        tune(spec, tmp_path / "out", workers=1, progress=False)
    assert not (tmp_path / "out").exists()


def test_a_tuning_that_finds_nothing_better_than_the_paper_writes_the_papers_gains(tmp_path):
    # Every gain within [50, 100] chatters far more than the paper's 2.0.
    spec = parse({**SPEC, "tune": {GAIN: [50.0, 100.0]},
                  "optimizer": {"maxiter": 1, "popsize": 2, "tol": 0.0}})
    from pam_arm_analysis.sweeps.tune_output import summary

    result = tune(spec, tmp_path / "out", workers=1, progress=False)
    assert result.chosen == 0 and not result.improved and result.best[GAIN] == 2.0
    assert min(row["cost"] for row in result.rows[1:]) > result.paper["cost"]
    params = yaml.safe_load((tmp_path / "out" / PARAMS).read_text())
    assert params["pam_arm_controller"]["ros__parameters"]["sta.gain"] == 2.0
    assert "No candidate had a lower cost than the paper's" in (tmp_path / "out" / REPORT
                                                                ).read_text()
    assert "none beat the paper's gains (sta.gain = 2;" in summary(result, tmp_path / "out")
    assert pq.read_table(tmp_path / "out" / TABLE).to_pydict()["chosen"][0] is True


def test_a_spec_file_reads_numbers_as_people_write_them(tmp_path):
    from pam_arm_analysis.sweeps.tune_spec import load

    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(SPEC).replace("- 5.0", "- 5e0").replace("- 30.0", "- 3e1"))
    assert "5e0" in path.read_text()  # YAML 1.1 would read a string
    assert sorted(load(path).bounds) == [(GAIN, 0.0, 5.0), (SLOPE, 0.5, 30.0)]


def test_any_double_parameter_of_the_controller_can_be_tuned():
    from pam_arm_common.names import LAWS
    from pam_arm_common.schema import specs
    from pam_arm_control.law import ControllerConfig

    doubles = [s for s in specs(ControllerConfig) if s.kind == "double"]
    assert {"surface_slope", "csmc.gain", "sta.gain", "sta.integral_gain"} <= {
        s.name for s in doubles}
    for entry in doubles:
        low = entry.default * 0.5 if entry.default else 0.0
        key = f"pam_arm_controller:{entry.name}"
        owner = entry.name.split(".")[0]  # a law's own gains with that law, the rest with any
        base = {"pam_arm_controller": {"law": owner}} if owner in LAWS else {}
        spec = parse({**SPEC, "base": base, "tune": {key: [low, entry.default or 1.0]}})
        assert spec.keys == (key,) and spec.paper() == (entry.default,)


def test_the_readme_example_is_a_spec_that_parses():
    from pathlib import Path

    readme = (Path(__file__).parents[3] / "README.md").read_text()
    section = readme[readme.index("## Tuning"):]
    block = section[section.index("```yaml") + len("```yaml"):section.index("```\n", 10)]
    spec = parse(yaml.safe_load(block))
    assert spec.keys == (SLOPE, GAIN, "pam_arm_controller:sta.integral_gain")
    assert spec.budget == 12 * 7
