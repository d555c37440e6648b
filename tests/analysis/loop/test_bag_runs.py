"""A recorded run is the run: bag → Run gives the live metrics, and a lockstep bag recorded
from separate processes has the same content every time."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from rclpy.serialization import deserialize_message

from pam_arm import graph
from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.runs import read_run
from pam_arm_analysis.loop.scenarios import Scenario
from pam_arm_analysis.loop.simulate import simulate
from pam_arm_bag import BagReader
from pam_arm_common.ros.messages import message_class
from pam_arm_common.ros.process import run

LOOP_TOPICS = ("/clock", "/joint_states", "/reference", "/delta_p", "/controller_state")


def _scenario(law: str, profile: str, duration: float) -> Scenario:
    return Scenario.paper(law, profile).with_parameters(
        plant={"duration": duration}, reference={"steps.times": (0.0, 1.0)})


def test_metrics_from_a_bag_equal_the_live_ones(tmp_path):
    scenario = _scenario("sta", "steps", 3.0)
    bag = tmp_path / "run"
    assert run(lambda context: graph.build(context, scenario.parameters(), record=bag)) == 0
    recorded = read_run(bag)
    live = simulate(scenario)
    for name in ("t", "q", "qdot", "q_d", "e", "s", "u_eq", "u_sw", "delta_p"):
        np.testing.assert_array_equal(getattr(recorded, name), getattr(live, name), err_msg=name)
    # τ is computed on arrays offline and per step in the plant: the same to rounding.
    np.testing.assert_allclose(recorded.tau, live.tau, rtol=1e-12, atol=1e-9)
    from_bag = dataclasses.asdict(metrics.compute(recorded))
    from_live = dataclasses.asdict(metrics.compute(live))
    torque = [k for k in from_live if k.startswith("torque")]
    for key in torque:
        assert from_bag.pop(key) == pytest.approx(from_live.pop(key), rel=1e-9), key
    np.testing.assert_equal(from_bag, from_live)  # NaN (no data after settling) equals NaN
    assert recorded.parameters["pam_arm_controller"]["law"] == "sta"
    assert recorded.parameters["pam_arm_reference"]["steps.times"] == (0.0, 1.0)


def _stamp(msg):
    """The sim time a loop message is for, or None for one without a stamp (ΔP)."""
    stamp = getattr(msg, "clock", None) or getattr(getattr(msg, "header", None), "stamp", None)
    return None if stamp is None else (stamp.sec, stamp.nanosec)


def _loop_content(bag) -> dict[str, list]:
    """The decoded messages per topic: CDR's alignment padding is not content (rclpy leaves
    whatever was in memory there), so bytes may differ where messages do not.

    A lockstep plant that waits a second for an answer sends its state again (a lost peer is
    told again); on a loaded machine that can happen, so a message repeating the previous
    one of its topic, stamp and all, is the same state told twice and is counted once."""
    with BagReader(bag) as reader:
        types = {t: message_class(reader.topics[t].type) for t in LOOP_TOPICS}
        out = {t: [] for t in LOOP_TOPICS}
        for m in reader.messages(list(LOOP_TOPICS)):
            msg = deserialize_message(bytes(m.data), types[m.topic])
            kept = out[m.topic]
            if kept and _stamp(msg) is not None and _stamp(msg) == _stamp(kept[-1]):
                assert msg == kept[-1], (m.topic, "two different messages for one time")
                continue
            kept.append(msg)
    return out


@pytest.mark.subprocess
def test_a_lockstep_bag_from_separate_processes_is_the_same_every_time(tmp_path):
    scenario = _scenario("csmc", "steps", 2.0)
    contents = []
    for i in range(2):
        bag = tmp_path / f"run{i}"
        code = graph.run_processes(graph.commands(scenario.parameters(), record=bag), timeout=120)
        assert code == 0
        contents.append(_loop_content(bag))
    first, second = contents
    for topic in LOOP_TOPICS:
        a, b = first[topic], second[topic]
        assert len(a) == len(b) == 2000, (topic, len(a), len(b))
        differ = [i for i, (x, y) in enumerate(zip(a, b)) if x != y]
        assert not differ, (topic, len(differ), differ[:3], a[differ[0]], b[differ[0]])
