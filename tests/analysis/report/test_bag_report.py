"""``pam-arm report`` on the user's own bags: any law, profile, rig level, namespace and
topic selection, recorded through the graph in lockstep, gives the numbers that
``metrics.compute`` gives on the same run simulated offline, to the last float; bad bags are
refused with one line before anything is written."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pam_arm import graph
from pam_arm.demo import SAMPLE
from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.runs import read_run
from pam_arm_analysis.loop.scenarios import RIG_CONTROLLER, RIG_LEVELS, Scenario
from pam_arm_analysis.loop.simulate import simulate
from pam_arm_analysis.report import ReportError, measure, report
from pam_arm_analysis.report.figures import draw
from pam_arm_analysis.report.measures import METRICS, scored, settle_time
from pam_arm_bag import BagReader, BagWriter
from pam_arm_common.names import CONTROLLER_STATE, DELTA_P, JOINT_STATES, RECORDER_NODE, REFERENCE
from pam_arm_common.ros.process import run

BAGS = Path(__file__).resolve().parents[3] / "bags"


def _scenario(law: str, profile: str, duration: float = 2.0, **plant) -> Scenario:
    return Scenario.paper(law, profile).with_parameters(
        plant={"duration": duration, **plant}, reference={"steps.times": (0.0, 1.0)})


def _record(folder, scenario: Scenario, namespace=None, topics=None):
    params = scenario.parameters()
    if topics is not None:
        params[RECORDER_NODE] = {"topics": list(topics)}
    code = run(lambda context: graph.build(context, params, namespace=namespace, record=folder))
    assert code == 0
    return folder


def _offline(scenario: Scenario, truth: bool = True) -> metrics.Metrics:
    """metrics.compute on the offline run, scored as the report scores a bag."""
    live = simulate(scenario)
    if not truth:  # what a bag without plant_state holds: the measured q
        live = live.__class__(**{**live.__dict__, "q": live.q_measured,
                                 "qdot": live.qdot_measured})
    return metrics.compute(scored(live), settle=settle_time(live.t))


def _numbers(document: dict, i: int = 0) -> dict:
    return {k: v["value"] for k, v in document["runs"][i]["values"].items()}


def _assert_equal(numbers: dict, m: metrics.Metrics) -> None:
    for key in ("rms_error", "max_error", "total_variation", "high_frequency_share",
                "high_frequency_rms", "over_p0", "peak_delta_p"):
        assert numbers[key] == getattr(m, key), key


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("bags")


@pytest.mark.parametrize("law", ["csmc", "sta"])
@pytest.mark.parametrize("profile", ["sines", "steps"])
def test_a_lockstep_bag_of_each_law_and_profile_gives_the_offline_numbers(folder, law, profile):
    scenario = _scenario(law, profile)
    bag = _record(folder / f"{law}_{profile}", scenario)
    out = folder / f"report_{law}_{profile}"
    report([bag], out, draw=False)
    document = json.loads((out / "metrics.json").read_text())
    assert document["runs"][0]["scored_on"] == "truth"
    _assert_equal(_numbers(document), _offline(scenario))
    steps = document["runs"][0]["steps"]
    assert [s["time"] for s in steps] == ([0.0, 1.0] if profile == "steps" else [0.0])
    assert steps == [s.to_dict() for s in measure(bag.name, simulate(scenario)).steps]
    if profile == "sines":  # no level to rise to
        assert steps[0]["rise_time"] == {"value": None, "unit": "s",
                                         "why": "q_d moves over the segment: no level to rise to"}


def test_the_step_metrics_of_a_first_order_response():
    # q = q_d − move·exp(−t/τ): rise time 10-90 % = τ ln 9, no overshoot, settles into
    # |e| ≤ 0.01 rad at τ ln(move/0.01), steady-state e = the mean of the last tenth.
    tau, move, dt = 0.2, 1.0, 1e-3
    t = np.arange(0.0, 3.0, dt)
    q_d = np.full_like(t, 2.0)
    q = q_d - move * np.exp(-t / tau)
    run_ = simulate(_scenario("sta", "steps", 0.01))
    run_ = run_.__class__(**{**{k: np.zeros_like(t) for k in run_.__dict__
                                if isinstance(getattr(run_, k), np.ndarray)},
                             "t": t, "q": q, "q_d": q_d, "e_dot": np.zeros_like(t)})
    step = measure("first order", run_).steps[0].values
    assert step["rise_time"].value == pytest.approx(tau * np.log(9.0), abs=2 * dt)
    assert step["overshoot"].value == 0.0
    assert step["settling_time"].value == pytest.approx(tau * np.log(move / 0.01), abs=2 * dt)
    tail = (q - q_d)[int(len(t) * 0.9):]
    assert step["steady_state_error"].value == np.mean(tail)


def test_the_sensors_rig_is_scored_on_the_truth(folder):
    scenario = Scenario.paper("sta", "sines").with_parameters(
        plant={"duration": 2.0, **RIG_LEVELS["sensors"]}, controller=RIG_CONTROLLER["sensors"])
    bag = _record(folder / "sensors", scenario)
    recorded = read_run(bag)
    assert recorded.truth
    assert not np.array_equal(recorded.q, recorded.q_measured)  # the encoder and the noise
    m = measure("sensors", recorded)
    truth = _offline(scenario)
    assert m.values["rms_error"].value == truth.rms_error
    assert m.values["rms_error"].value != _offline(scenario, truth=False).rms_error
    assert m.values["time_saturated"].value == metrics.time_above(
        recorded.t, recorded.saturated, 0.5)


def test_a_bag_without_plant_state_is_scored_on_the_measured_q(folder):
    scenario = _scenario("sta", "steps")
    bag = _record(folder / "no_truth", scenario,
                  topics=[JOINT_STATES, REFERENCE, DELTA_P, CONTROLLER_STATE])
    out = folder / "report_no_truth"
    report([bag], out, draw=False)
    document = json.loads((out / "metrics.json").read_text())
    run_ = document["runs"][0]
    assert run_["scored_on"] == "measured"
    assert any("measured q" in note for note in run_["notes"])
    _assert_equal(_numbers(document), _offline(scenario, truth=False))
    assert "scored on the measured q" in (out / "report.md").read_text()


def test_a_bag_of_states_references_and_commands_alone_gives_the_commands(folder):
    scenario = _scenario("csmc", "steps")
    bag = _record(folder / "three_topics", scenario, topics=[JOINT_STATES, REFERENCE, DELTA_P])
    recorded = read_run(bag)
    live = simulate(scenario)
    np.testing.assert_array_equal(recorded.t, live.t)
    np.testing.assert_array_equal(recorded.delta_p, live.delta_p)
    np.testing.assert_array_equal(recorded.e, live.q_measured - live.q_d)


def test_a_namespaced_bag(folder):
    scenario = _scenario("sta", "steps")
    bag = _record(folder / "arm2", scenario, namespace="/arm2")
    with BagReader(bag) as reader:
        assert "/arm2/joint_states" in reader.topics
    m = measure("arm2", read_run(bag))
    assert m.values["rms_error"].value == _offline(scenario).rms_error


def test_the_sample_bag_of_5_s_is_measured_over_its_second_half():
    m = measure("sample", read_run(BAGS / "sample"))
    assert m.settle == 2.5 and m.duration == 5.0
    offline = _offline(SAMPLE)
    assert m.values["rms_error"].value == offline.rms_error
    assert all(m.values[key].value is not None for key in METRICS)


def test_three_bags_side_by_side(folder, tmp_path):
    bags = [folder / "csmc_steps", folder / "sta_steps", folder / "arm2"]
    for bag, (law, profile) in zip(bags[:2], [("csmc", "steps"), ("sta", "steps")]):
        if not bag.exists():
            _record(bag, _scenario(law, profile))
    path = report(bags, tmp_path / "side")
    text = path.read_text()
    header = next(line for line in text.splitlines() if line.startswith("| metric"))
    assert header == "| metric | unit | csmc_steps | sta_steps | arm2 |"
    document = json.loads((tmp_path / "side" / "metrics.json").read_text())
    values = [_numbers(document, i)["rms_error"] for i in range(3)]
    assert document["best"]["rms_error"] == ["csmc_steps", "sta_steps", "arm2"][
        int(np.argmin(values))]
    assert f"(×{values[1] / values[0]:.2g}" in text or f"×{values[1] / values[0]:.2f}" in text
    for stem in ("tracking", "error", "delta_p", "surface", "phase", "spectrum", "pressures"):
        assert (tmp_path / "side" / f"{stem}.png").stat().st_size > 10_000, stem
    figures = draw([(measure(b.name, r), r) for b, r in ((b, read_run(b)) for b in bags)])
    assert len(figures["error"].axes[0].get_lines()) == 3


def _copy_from(source, folder, start_ns: int):
    """A bag of ``source``'s messages from ``start_ns`` on: one recorded from mid-run."""
    with BagReader(source) as reader, BagWriter(folder) as writer:
        for name, info in reader.topics.items():
            writer.add_topic(name, info.type, info.offered_qos_profiles,
                             info.type_description_hash)
        for node, values in reader.parameters().items():
            writer.add_parameters(node, values, 0)
        for m in reader.messages(start=start_ns, order="file"):
            writer.write(m.topic, bytes(m.data), m.log_time, m.publish_time, m.sequence)
    return folder


def test_a_bag_from_the_middle_of_a_run_is_analysed_from_its_start(tmp_path):
    bag = _copy_from(BAGS / "sample", tmp_path / "late", 3_000_000_000)
    m = measure("late", read_run(bag))
    assert m.start >= 3.0
    assert any("middle of a run" in note for note in m.notes)


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "pam_arm.cli", "report", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


def _damaged(tmp_path):
    bag = tmp_path / "damaged"
    shutil.copytree(BAGS / "sample", bag)
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 3] = bytes(b ^ 0xFF for b in data[middle:middle + 3])
    mcap.write_bytes(bytes(data))
    return bag


def _foreign(tmp_path):
    """A bag with joint_states of another arm (joint ``shoulder``), references and commands."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from trajectory_msgs.msg import JointTrajectory

    bag = tmp_path / "foreign"
    with BagWriter(bag) as writer:
        for topic, type_ in (("/joint_states", "sensor_msgs/msg/JointState"),
                             ("/reference", "trajectory_msgs/msg/JointTrajectory"),
                             ("/delta_p", "std_msgs/msg/Float64")):
            writer.add_topic(topic, type_)
        for k in range(3):
            js = JointState(name=["shoulder"], position=[0.1], velocity=[0.0])
            js.header.stamp.nanosec = k * 1_000_000
            writer.write("/joint_states", serialize_message(js), k)
            writer.write("/reference", serialize_message(JointTrajectory()), k)
            writer.write("/delta_p", serialize_message(Float64(data=1.0)), k)
    return bag


@pytest.mark.parametrize("make, says", [
    (lambda tmp: tmp / "missing", "no such bag"),
    (_foreign, "no joint_states for a joint named 'elbow'"),
    (_damaged, "damaged"),
    (lambda tmp: (tmp / "empty").mkdir() or tmp / "empty", "no .mcap file"),
])
def test_a_bad_bag_gives_one_error_line_and_writes_nothing(tmp_path, make, says):
    bag = make(tmp_path)
    out = tmp_path / "out"
    result = _cli(BAGS / "sample", bag, "--output", out, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], lines
    assert "Traceback" not in result.stdout + result.stderr
    assert not out.exists()


def test_a_folder_of_other_files_is_not_written_into(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ReportError, match="holds other files"):
        report([BAGS / "sample"], out)
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_the_best_run_of_a_metric():
    from pam_arm_analysis.report.measures import RunMeasures, Value
    from pam_arm_analysis.report.text import best

    def run_(name, value):
        return RunMeasures(name, "", "truth", 0.0, 1.0, 0.5, {"x": Value(value, "s")}, ())

    assert best([run_("a", 1.0), run_("b", 0.5), run_("c", 0.5)], "x") == "b"
    assert best([run_("a", 0.0), run_("b", 0.0)], "x") is None  # no run is better
    assert best([run_("a", None), run_("b", 2.0)], "x") == "b"
    assert best([run_("a", 1.0)], "x") is None
