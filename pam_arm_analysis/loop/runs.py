"""A recorded pam-arm run back as a :class:`pam_arm_analysis.loop.simulate.Run`, so that the
metrics and the report analyse bags with the same code as offline runs.

The bag's messages are decoded with the generated message classes
(``rclpy.serialization.deserialize_message``), hence this module apart from the ROS-free
:mod:`pam_arm_bag.reader`. The steps of the Run are those the controller answered
(``controller_state``), in time order; each is joined by its stamp [ns] with the plant's
``joint_states`` (q, q̇, τ) and the ``reference`` (q_d, q̇_d, q̈_d) for the same time; in
realtime runs, where the controller uses the newest reference, the newest reference stamped at
or before the step is taken. The parameters are those the recorder stored for the graph's three
nodes, by their default names, restricted to the names of their config schemas (what
:meth:`pam_arm_analysis.loop.scenarios.Scenario.parameters` gives).

``applied`` (the command the plant held over each step, after delay and clip) is rebuilt from
``delta_p`` with the plant's own rules (:class:`pam_arm_sim.plant.Plant`: refusal of bad
commands, ``command_delay``, ``delta_p_limit``, from the stored plant parameters). The plant
publishes what it did on ``plant_state`` (the command held before the clip, the ΔP_a acting
at t_k), but a run is read from the four topics of :data:`RUN_TOPICS` alone, so that bags
recorded without ``plant_state`` read alike; ``acting`` is then left out (None). The rebuilt
``applied`` is exact in lockstep; in realtime the plant holds whatever command is newest at
its step, which ``delta_p`` alone cannot tell exactly.
"""

from __future__ import annotations

import bisect
import os
from pathlib import Path
from typing import Iterable

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from pam_arm_analysis.loop.scenarios import NODE_CONFIGS
from pam_arm_analysis.loop.simulate import Run
from pam_arm_bag import BagReader
from pam_arm_common.names import (CONTROLLER_STATE, DELTA_P, JOINT_STATES, PLANT_NODE,
                                  REFERENCE, STATE_FIELDS)
from pam_arm_common.schema import from_parameters, specs
from pam_arm_common.simtime import stamp_to_ns
from pam_arm_sim.plant import Plant, PlantConfig

__all__ = ["read_run"]

#: The topics a run is made of, by their relative names.
RUN_TOPICS = (JOINT_STATES, REFERENCE, DELTA_P, CONTROLLER_STATE)


def run_topics(topics: Iterable[str], namespace: str | None = None) -> dict[str, str]:
    """Relative name → the bag's topic for each of :data:`RUN_TOPICS`.

    With ``namespace`` (e.g. ``/arm2``) the topics under it; without, the one topic of each
    name, and a ValueError when the bag holds several arms (name the namespace then)."""
    topics = list(topics)
    out = {}
    for rel in RUN_TOPICS:
        if namespace is not None:
            want = namespace.rstrip("/") + "/" + rel
            found = [want] if want in topics else []
        else:
            found = [t for t in topics if t.rsplit("/", 1)[-1] == rel]
        if not found:
            raise ValueError(f"no {rel} topic in the bag"
                             + (f" under {namespace}" if namespace is not None else ""))
        if len(found) > 1:
            raise ValueError(f"several {rel} topics in the bag ({', '.join(sorted(found))}): "
                             f"give the namespace of the arm")
        out[rel] = found[0]
    return out


def _parameters(stored: dict[str, dict], namespace: str) -> dict[str, dict]:
    out = {}
    for fqn, values in stored.items():
        node_ns, _, name = fqn.rpartition("/")
        cls = NODE_CONFIGS.get(name)
        if cls is None or (node_ns or "/").rstrip("/") != namespace.rstrip("/"):
            continue
        names = {s.name for s in specs(cls)}
        out[name] = {k: tuple(v) if isinstance(v, list) else v
                     for k, v in values.items() if k in names}
    return out


def read_run(path: str | os.PathLike, namespace: str | None = None) -> Run:
    """The run recorded in the bag at ``path`` (folder or ``.mcap``), see the module docstring.

    Raises :class:`pam_arm_bag.BagError` for a bag that cannot be read and ValueError for
    one that holds no pam-arm run (a topic missing, no controlled step).
    """
    with BagReader(Path(path)) as reader:
        names = run_topics(reader.topics, namespace)
        ns = names[CONTROLLER_STATE].rsplit("/", 1)[0]
        by_topic = {v: k for k, v in names.items()}
        states: dict[int, tuple] = {}
        refs: dict[int, tuple] = {}
        control: dict[int, list] = {}
        labels: list[str] | None = None
        wanted = [names[t] for t in (JOINT_STATES, REFERENCE, CONTROLLER_STATE)]
        for msg in reader.messages(wanted, order="file"):
            kind = by_topic[msg.topic]
            if kind == JOINT_STATES:
                js = deserialize_message(msg.data, JointState)
                if js.position and js.velocity:
                    states[stamp_to_ns(js.header.stamp)] = (js.position[0], js.velocity[0],
                                                    js.effort[0] if js.effort else float("nan"))
            elif kind == REFERENCE:
                jt = deserialize_message(msg.data, JointTrajectory)
                if jt.points:
                    p = jt.points[0]
                    refs[stamp_to_ns(jt.header.stamp)] = (
                        p.positions[0] if p.positions else float("nan"),
                        p.velocities[0] if p.velocities else 0.0,
                        p.accelerations[0] if p.accelerations else 0.0)
            else:
                cs = deserialize_message(msg.data, Float64MultiArray)
                if labels is None:
                    label = cs.layout.dim[0].label if cs.layout.dim else ""
                    labels = label.split(",") if label else list(STATE_FIELDS)
                row = list(cs.data)
                if len(row) >= len(labels):
                    control[round(row[labels.index("t")] * 1e9)] = row
        stored = reader.parameters()
    if not control:
        raise ValueError(f"{path}: no controller_state message: not a pam-arm run")
    col = {name: labels.index(name) for name in labels}
    steps = sorted(control)
    ref_stamps = sorted(refs)
    nan = float("nan")
    n = len(steps)
    arrays = {k: np.full(n, nan) for k in ("q", "qdot", "tau", "q_d", "qdot_d", "qddot_d")}
    for i, t_ns in enumerate(steps):
        state = states.get(t_ns)
        if state is not None:
            arrays["q"][i], arrays["qdot"][i], arrays["tau"][i] = state
        ref = refs.get(t_ns)
        if ref is None and ref_stamps:
            j = bisect.bisect_right(ref_stamps, t_ns) - 1
            ref = refs[ref_stamps[j]] if j >= 0 else None
        if ref is not None:
            arrays["q_d"][i], arrays["qdot_d"][i], arrays["qddot_d"][i] = ref
    table = np.array([control[t] for t in steps], dtype=float)

    def column(name: str, default: float = nan) -> np.ndarray:
        return table[:, col[name]].copy() if name in col else np.full(n, default)

    parameters = _parameters(stored, ns or "/")
    delta_p = column("delta_p")
    return Run(
        t=np.array(steps, dtype=float) / 1e9,
        **arrays,
        e=column("e"), e_dot=column("e_dot"), s=column("s"), u_eq=column("u_eq"),
        u_sw=column("u_sw"), delta_p=delta_p,
        applied=_applied(delta_p, parameters.get(PLANT_NODE, {})),
        law=column("law", 0.0).astype(np.int8), integral=column("sta_z"),
        parameters=parameters,
    )


def _applied(delta_p: np.ndarray, plant_parameters: dict) -> np.ndarray:
    """ΔP held by the plant over each step, by the plant's own rules (see module doc)."""
    try:
        config = from_parameters(PlantConfig, plant_parameters)
    except ValueError:
        config = PlantConfig()
    plant = Plant.from_config(config)
    q0, qdot0 = plant.q, plant.qdot
    out = np.empty_like(delta_p)
    step = plant.step
    for k, dp in enumerate(delta_p.tolist()):
        # Only the command path matters here: the state is put back every step, so that the
        # integration it also does can never run away.
        plant.q, plant.qdot = q0, qdot0
        step(dp)
        out[k] = plant.applied
    return out

