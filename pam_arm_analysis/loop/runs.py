"""A recorded pam-arm run back as a :class:`pam_arm_analysis.loop.simulate.Run`, so that the
metrics and the reports analyse bags with the same code as offline runs.

The bag's messages are decoded through the loop's fixed layouts (:mod:`pam_arm_common.wire`)
where they have them, else with the generated message classes, hence this module apart from
the ROS-free :mod:`pam_arm_bag.reader`. The joint is read by its name (``elbow``) wherever a
message holds several.

The steps of the Run are those the controller answered (``controller_state``), in time order;
a bag without ``controller_state`` (filtered down to ``joint_states``, ``reference`` and
``delta_p``, or recorded from another controller) takes the steps of ``joint_states`` instead,
each with the last ΔP the bag received before the next state (the command the plant held over
that step), and e, ė, s computed from the measured state and the stored ``surface_slope``.
Each step is joined by its stamp [ns] with the plant's ``joint_states`` (q, q̇, τ) and the
``reference`` (q_d, q̇_d, q̈_d) for the same time; in realtime runs, where the controller uses
the newest reference, the newest reference stamped at or before the step is taken.

With ``plant_state`` in the bag, q and q̇ are the truth it carries, ``joint_states`` gives
``q_measured``/``qdot_measured``, and ``plant_state`` gives the ΔP_a acting, the muscle
pressures and the saturation flag. Without it (a real rig), q and q̇ are what the sensors
measured and :attr:`Run.truth` is False. A bag that ``pam-arm bag reindex`` recovered around
a damaged chunk names the log times it lost (:attr:`Run.lost`).

``applied`` (the ΔP the plant held over each step, after refusal, delay and clip) is rebuilt
from ``delta_p`` with the plant's own rules (:class:`pam_arm_sim.plant.Plant`, from the stored
plant parameters): exact in lockstep; in realtime the plant holds whatever command is newest
at its step, which a bag can tell only as closely as its receive order.
"""

from __future__ import annotations

import bisect
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from pam_arm_analysis.loop.scenarios import NODE_CONFIGS
from pam_arm_analysis.loop.simulate import Run
from pam_arm_bag import BagReader
from pam_arm_common import wire
from pam_arm_common.names import (
    CONTROLLER_NODE,
    CONTROLLER_STATE,
    DELTA_P,
    JOINT,
    JOINT_STATES,
    PLANT_NODE,
    PLANT_STATE,
    PLANT_STATE_FIELDS,
    REFERENCE,
    STATE_FIELDS,
)
from pam_arm_common.schema import from_parameters, specs
from pam_arm_common.simtime import stamp_to_ns
from pam_arm_control.law import ControllerConfig
from pam_arm_sim.plant import Plant, PlantConfig

__all__ = ["read_run", "NotARunError"]

#: The topics a run is made of, by their relative names: the first two are needed, and one
#: of the controller's two; ``plant_state`` adds the truth.
NEEDED = (JOINT_STATES, REFERENCE)
OPTIONAL = (CONTROLLER_STATE, DELTA_P, PLANT_STATE)
_NAN = float("nan")


class NotARunError(ValueError):
    """A bag that can be read but holds no pam-arm run (a topic or the joint missing)."""


def run_topics(topics: Iterable[str], namespace: str | None = None) -> dict[str, str]:
    """Relative name → the bag's topic, for each topic of a run the bag holds.

    With ``namespace`` (e.g. ``/arm2``) the topics under it; without, the one topic of each
    name, and a :class:`NotARunError` when the bag holds several arms (name the namespace
    then) or lacks ``joint_states``, ``reference`` or both of ``controller_state`` and
    ``delta_p``.
    """
    topics = list(topics)
    out = {}
    for rel in NEEDED + OPTIONAL:
        if namespace is not None:
            want = namespace.rstrip("/") + "/" + rel
            found = [want] if want in topics else []
        else:
            found = [t for t in topics if t.rsplit("/", 1)[-1] == rel]
        if len(found) > 1:
            raise NotARunError(f"several {rel} topics in the bag ({', '.join(sorted(found))}): "
                               f"give the namespace of the arm")
        if found:
            out[rel] = found[0]
    where = f" under {namespace}" if namespace is not None else ""
    for rel in NEEDED:
        if rel not in out:
            raise NotARunError(f"no {rel} topic in the bag{where}: not a pam-arm run")
    if CONTROLLER_STATE not in out and DELTA_P not in out:
        raise NotARunError(f"neither {CONTROLLER_STATE} nor {DELTA_P} in the bag{where}: "
                           f"no command to analyse")
    return out


class _Decoders:
    """Each loop message's values: the fast fixed layout, else the message class."""

    def __init__(self) -> None:
        self.joint_state = wire.joint_state(JOINT)
        self.reference = wire.reference(JOINT)
        self.float64 = wire.float64()
        self._arrays: dict[str, tuple[list[str], wire.Template]] = {}

    def state(self, data: bytes) -> tuple | None:
        """(stamp [ns], q, q̇, τ) of the joint, or None for a message without it."""
        fast = self.joint_state.read(data)
        if fast is not None:
            sec, nanosec, q, qdot, tau = fast
            return sec * 1_000_000_000 + nanosec, q, qdot, tau
        js = deserialize_message(data, JointState)
        if JOINT not in js.name:
            return None
        i = list(js.name).index(JOINT)
        if i >= len(js.position) or i >= len(js.velocity):
            return None
        tau = js.effort[i] if i < len(js.effort) else _NAN
        return stamp_to_ns(js.header.stamp), js.position[i], js.velocity[i], tau

    def point(self, data: bytes) -> tuple | None:
        """(stamp [ns], q_d, q̇_d, q̈_d) of the joint, or None for a message without it."""
        fast = self.reference.read(data)
        if fast is not None:
            sec, nanosec, *values = fast
            return (sec * 1_000_000_000 + nanosec, *values)
        jt = deserialize_message(data, JointTrajectory)
        if JOINT not in jt.joint_names or not jt.points:
            return None
        i, p = list(jt.joint_names).index(JOINT), jt.points[0]

        def item(values, default):
            return values[i] if i < len(values) else default

        return (stamp_to_ns(jt.header.stamp), item(p.positions, _NAN), item(p.velocities, 0.0),
                item(p.accelerations, 0.0))

    def command(self, data: bytes) -> float:
        """ΔP [kPa] of a ``delta_p`` message."""
        fast = self.float64.read(data)
        return fast[0] if fast is not None else deserialize_message(data, Float64).data

    def row(self, topic: str, data: bytes, default: tuple[str, ...]) -> tuple[list[str], tuple]:
        """(labels, values) of a labelled Float64MultiArray (``controller_state``,
        ``plant_state``); the labels are those of the topic's first message.
        """
        known = self._arrays.get(topic)
        if known is not None:
            fast = known[1].read(data)
            if fast is not None:
                return known[0], fast
        msg = deserialize_message(data, Float64MultiArray)
        if known is None:
            label = msg.layout.dim[0].label if msg.layout.dim else ""
            labels = label.split(",") if label else list(default)
            self._arrays[topic] = (labels, wire.float64_array(tuple(labels)))
            known = self._arrays[topic]
        return known[0], tuple(msg.data)


def _read(reader: BagReader, names: dict[str, str]) -> dict:
    """Every loop message of the bag, decoded, by kind (file order = the order received)."""
    decode = _Decoders()
    by_topic = {topic: rel for rel, topic in names.items()}
    got: dict = {"states": {}, "state_order": [], "refs": {}, "control": {}, "truth": {},
                 "commands": [], "foreign": 0, "labels": {}}
    for msg in reader.messages(list(names.values()), order="file"):
        kind, data = by_topic[msg.topic], bytes(msg.data)
        if kind == JOINT_STATES:
            state = decode.state(data)
            if state is None:
                got["foreign"] += 1
                continue
            if state[0] not in got["states"]:
                got["state_order"].append(state[0])
            got["states"][state[0]] = state[1:]
        elif kind == REFERENCE:
            point = decode.point(data)
            if point is not None:
                got["refs"][point[0]] = point[1:]
        elif kind == DELTA_P:
            # The command answering the latest state received so far.
            got["commands"].append((len(got["state_order"]), decode.command(data)))
        else:
            default = STATE_FIELDS if kind == CONTROLLER_STATE else PLANT_STATE_FIELDS
            labels, row = decode.row(msg.topic, data, default)
            got["labels"][kind] = labels
            if len(row) >= len(labels):
                table = got["control"] if kind == CONTROLLER_STATE else got["truth"]
                table[round(row[labels.index("t")] * 1e9)] = row
    return got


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


def _config(cls, stored: dict):
    """The node's config from its stored parameters; the defaults where they do not fit."""
    try:
        return from_parameters(cls, stored)
    except ValueError:
        return cls()


def read_run(path: str | os.PathLike, namespace: str | None = None) -> Run:
    """The run recorded in the bag at ``path`` (folder or ``.mcap``), see the module docstring.

    Parameters
    ----------
    path : path-like
        The bag folder, or one ``.mcap`` file.
    namespace : str, optional
        The arm's namespace (``/arm2``) when the bag holds several arms.

    Raises
    ------
    pam_arm_bag.BagError
        A bag that cannot be read (missing, not MCAP, damaged).
    NotARunError
        A bag that holds no pam-arm run (a topic or the joint missing, no controlled step).
    """
    with BagReader(Path(path)) as reader:
        names = run_topics(reader.topics, namespace)
        got = _read(reader, names)
        stored = reader.parameters()
        lost = tuple((start / 1e9, end / 1e9) for start, end in reader.lost_spans())
    ns = names[JOINT_STATES].rsplit("/", 1)[0]
    parameters = _parameters(stored, ns or "/")
    if not got["states"]:
        raise NotARunError(f"{path}: no joint_states for a joint named {JOINT!r}: "
                           f"not a pam-arm run")
    if got["control"]:
        run = _from_controller(got)
    else:
        run = _from_commands(got, parameters.get(CONTROLLER_NODE, {}))
    if not len(run["t"]):
        raise NotARunError(f"{path}: no controlled step: not a pam-arm run")
    _join_truth(run, got)
    return Run(**run, applied=_applied(run["delta_p"], parameters.get(PLANT_NODE, {})),
               parameters=parameters, lost=lost)


def _join_inputs(steps: list[int], got: dict) -> dict[str, np.ndarray]:
    """q, q̇, τ and q_d, q̇_d, q̈_d at each step (NaN where the bag has none)."""
    n = len(steps)
    out = {k: np.full(n, _NAN) for k in ("q", "qdot", "tau", "q_d", "qdot_d", "qddot_d")}
    states, refs = got["states"], got["refs"]
    ref_stamps = sorted(refs)
    for i, t_ns in enumerate(steps):
        state = states.get(t_ns)
        if state is not None:
            out["q"][i], out["qdot"][i], out["tau"][i] = state
        ref = refs.get(t_ns)
        if ref is None and ref_stamps:
            j = bisect.bisect_right(ref_stamps, t_ns) - 1
            ref = refs[ref_stamps[j]] if j >= 0 else None
        if ref is not None:
            out["q_d"][i], out["qdot_d"][i], out["qddot_d"][i] = ref
    return out


def _from_controller(got: dict) -> dict:
    """The steps the controller answered, with its e, ė, s, u and ΔP."""
    control, labels = got["control"], got["labels"][CONTROLLER_STATE]
    col = {name: i for i, name in enumerate(labels)}
    steps = sorted(control)
    table = np.array([control[t] for t in steps], dtype=float)
    n = len(steps)

    def column(name: str, default: float = _NAN) -> np.ndarray:
        return table[:, col[name]].copy() if name in col else np.full(n, default)

    return {"t": np.array(steps, dtype=float) / 1e9, **_join_inputs(steps, got),
            "e": column("e"), "e_dot": column("e_dot"), "s": column("s"),
            "u_eq": column("u_eq"), "u_sw": column("u_sw"), "delta_p": column("delta_p"),
            "law": column("law", 0.0).astype(np.int8), "integral": column("sta_z")}


def _from_commands(got: dict, controller: dict) -> dict:
    """The states of ``joint_states``, each with the last ΔP received before the next state
    (held from the one before where none came), and e, ė, s from the measured state.
    """
    order = got["state_order"]
    steps = sorted(order)
    held = np.full(len(order) + 1, _NAN)
    for after, value in got["commands"]:  # in the order received: the last one stays
        held[after] = value
    by_stamp = dict(zip(order, held[1:]))
    delta_p = np.array([by_stamp[t] for t in steps])
    for k in range(1, len(delta_p)):  # a step the bag has no answer for holds the last one
        if np.isnan(delta_p[k]):
            delta_p[k] = delta_p[k - 1]
    run = {"t": np.array(steps, dtype=float) / 1e9, **_join_inputs(steps, got)}
    known = ~np.isnan(delta_p)
    if not known.any():
        raise NotARunError("no delta_p message after a joint_states: no command to analyse")
    first = int(np.argmax(known))  # states before the first command are not controlled
    run = {k: v[first:] for k, v in run.items()}
    slope = _config(ControllerConfig, controller).surface_slope
    e = run["q"] - run["q_d"]
    e_dot = run["qdot"] - run["qdot_d"]
    nan = np.full(len(e), _NAN)
    return {**run, "e": e, "e_dot": e_dot, "s": e_dot + slope * e, "u_eq": nan, "u_sw": nan,
            "delta_p": delta_p[first:], "law": None, "integral": None}


def _join_truth(run: dict, got: dict) -> None:
    """With ``plant_state``: the true q, q̇ and what the muscles did, at each step."""
    truth = got["truth"]
    if not truth:
        run["truth"] = False
        return
    labels = got["labels"][PLANT_STATE]
    col = {name: i for i, name in enumerate(labels)}
    stamps = np.round(run["t"] * 1e9).astype(np.int64)
    rows = [truth.get(int(t)) for t in stamps]
    have = np.array([row is not None for row in rows])
    if not have.any():
        run["truth"] = False
        return
    if not have.all():  # a bag cut mid-run: the steps the truth is known for
        for key, value in run.items():
            if isinstance(value, np.ndarray):
                run[key] = value[have]
        rows = [row for row in rows if row is not None]
    table = np.array(rows, dtype=float)

    def column(name: str) -> np.ndarray | None:
        return table[:, col[name]].copy() if name in col else None

    run["q_measured"], run["qdot_measured"] = run["q"], run["qdot"]
    run["q"], run["qdot"] = column("q"), column("q_dot")
    run["acting"] = column("delta_p_applied")
    run["saturated"] = column("saturated")
    bicep, tricep = column("p_bicep"), column("p_tricep")
    run["pressures"] = None if bicep is None or tricep is None else np.stack([bicep, tricep], 1)
    run["truth"] = True


def _applied(delta_p: np.ndarray, plant_parameters: dict) -> np.ndarray:
    """ΔP held by the plant over each step, by the plant's own rules (see module doc)."""
    plant = Plant.from_config(_config(PlantConfig, plant_parameters))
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
