"""The whole graph at once: the three nodes (and a recorder) in one process, or as processes.

What ``pam-arm run`` and ``pam-arm demo`` start. Parameters are given per node, by the
node's default name: ``{"pam_arm_controller": {"law": "sta"}, ...}``.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from pam_arm_common.names import (
    BRIDGE_NODE,
    CLOCK,
    CONTROLLER_NODE,
    CONTROLLER_STATE,
    DELTA_P,
    JOINT_STATES,
    LOOP_NODES,
    PLANT_NODE,
    PLANT_STATE,
    RECORDER_NODE,
    REFERENCE,
    REFERENCE_NODE,
)
from pam_arm_common.param_text import value_text

__all__ = ["NODES", "build", "commands", "run_processes", "stop_processes", "ros_arguments"]

#: Default node name → the module whose ``main`` runs it.
NODES = {
    PLANT_NODE: "pam_arm_sim.node",
    REFERENCE_NODE: "pam_arm_reference.node",
    CONTROLLER_NODE: "pam_arm_control.node",
    RECORDER_NODE: "pam_arm_bag.recorder",
    BRIDGE_NODE: "pam_arm_live.bridge",
}


def _overrides(values: dict) -> list[Parameter]:
    return [Parameter(name, value=list(v) if isinstance(v, tuple) else v)
            for name, v in values.items()]


#: The topics each loop node publishes, by their relative names.
_PUBLISHES = {PLANT_NODE: (JOINT_STATES, PLANT_STATE, CLOCK.lstrip("/")),
              REFERENCE_NODE: (REFERENCE,), CONTROLLER_NODE: (DELTA_P, CONTROLLER_STATE)}


def _recorded(parameters: dict[str, dict]) -> dict[str, dict]:
    """The parameters with every loop node waiting for the recorder before its first message:
    discovery between processes can take seconds (LOCALHOST discovery), and a node that
    started without it would leave the first messages of its topics out of the bag.
    """
    out = dict(parameters)
    recorded = {t.rsplit("/", 1)[-1] for t in parameters.get(RECORDER_NODE, {}).get("topics", ())}
    for name in LOOP_NODES:
        values = parameters.get(name, {})
        # A node none of whose topics the recorder takes has nothing to wait for.
        if not values.get("wait_for") and (not recorded or recorded & set(_PUBLISHES[name])):
            out[name] = {**values, "wait_for": (RECORDER_NODE,)}
    return out


def build(context: rclpy.Context, parameters: dict[str, dict], namespace: str | None = None,
          record: Path | None = None, live: bool = False) -> list[Node]:
    """The graph's nodes in ``context``, the recorder first so it sees the run from t = 0;
    with ``live`` the Foxglove bridge too.
    """
    from pam_arm_control.node import ControllerNode
    from pam_arm_reference.node import ReferenceNode
    from pam_arm_sim.node import PlantNode

    kw = dict(context=context, cli_args=_namespace_arguments(namespace))
    nodes: list[Node] = []
    if record is not None:
        parameters = _recorded(parameters)
    try:
        if record is not None:
            from pam_arm_bag.recorder import RecorderNode
            rec = {"output": str(record), **parameters.get(RECORDER_NODE, {})}
            nodes.append(RecorderNode(parameter_overrides=_overrides(rec), **kw))
        if live:
            from pam_arm_live.bridge import BridgeNode
            nodes.append(BridgeNode(parameter_overrides=_overrides(
                parameters.get(BRIDGE_NODE, {})), **kw))
        classes = {REFERENCE_NODE: ReferenceNode, CONTROLLER_NODE: ControllerNode,
                   PLANT_NODE: PlantNode}
        for name in LOOP_NODES:
            overrides = _overrides(parameters.get(name, {}))
            nodes.append(classes[name](parameter_overrides=overrides, **kw))
    except BaseException:
        # One refused its parameters: the ones made before it go too (the recorder closes
        # its bag, empty but readable).
        for node in reversed(nodes):
            getattr(node, "close", lambda: None)()
            node.destroy_node()
        raise
    return nodes


def _namespace_arguments(namespace: str | None) -> list[str] | None:
    """A second arm gets its own sim time: /clock is absolute, so it is remapped too."""
    if not namespace:
        return None
    return ["--ros-args", "-r", f"__ns:={namespace}",
            "-r", f"/clock:={namespace.rstrip('/')}/clock"]


def ros_arguments(values: dict) -> list[str]:
    """``-p name:=value`` arguments, values written as YAML as ``--ros-args`` reads them."""
    return [arg for name, value in values.items() for arg in ("-p", f"{name}:={value_text(value)}")]


def commands(parameters: dict[str, dict], namespace: str | None = None,
             record: Path | None = None, params_file: Path | None = None,
             live: bool = False) -> list[list[str]]:
    """One command line per node, as a user would type them in separate terminals."""
    if record is not None:
        parameters = _recorded(parameters)
    names = (([RECORDER_NODE] if record is not None else []) + ([BRIDGE_NODE] if live else [])
             + list(LOOP_NODES))
    out = []
    for name in names:
        values = dict(parameters.get(name, {}))
        if name == RECORDER_NODE:
            values = {"output": str(record), **values}
        args = [sys.executable, "-m", NODES[name], "--ros-args"]
        if params_file is not None:  # first: rcl lets the later -p win, as one process does
            args += ["--params-file", str(params_file)]
        args += ros_arguments(values)
        if namespace:
            args += _namespace_arguments(namespace)[1:]
        out.append(args)
    return out


def run_processes(cmds: list[list[str]], timeout: float | None = None) -> int:
    """Start one process per command; when the plant (the last) exits, or on Ctrl-C or
    SIGTERM, stop the others with SIGINT (then harder) and return the plant's exit code.

    A node that exits on its own with an error (it could not start: a bag that exists, a bad
    parameter) ends the run: the others are stopped and its exit code is returned (it has
    said why). One killed from outside (a negative code) is a fault the graph rides out.
    """
    procs: list[subprocess.Popen] = []
    stopping = []

    def on_signal(signum, frame):
        stopping.append(signum)
        if len(procs) == len(cmds):
            procs[-1].send_signal(signal.SIGINT)

    # Before the first process: a signal while they start stops those started, never one
    # left behind by a KeyboardInterrupt.
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for c in cmds:
            if stopping:  # interrupted before the plant was started: the others are stopped
                return 128 + stopping[0]
            procs.append(subprocess.Popen(c))
        if stopping:  # came during the plant's start, before on_signal could pass it on
            procs[-1].send_signal(signal.SIGINT)
        return _wait(procs, timeout)
    finally:
        stop_processes(procs)
        for s, handler in previous.items():
            signal.signal(s, handler)


def _failed(procs: list[subprocess.Popen]) -> subprocess.Popen | None:
    """The first node besides the plant that has exited with an error of its own."""
    return next((p for p in procs[:-1] if (p.poll() or 0) > 0), None)


def _wait(procs: list[subprocess.Popen], timeout: float | None, poll: float = 0.2) -> int:
    """The exit code of the run: the plant's, or that of a node that failed before it."""
    plant = procs[-1]
    deadline = None if timeout is None else time.monotonic() + timeout
    while True:
        try:
            return plant.wait(timeout=poll)
        except subprocess.TimeoutExpired:
            pass
        failed = _failed(procs)
        if failed is not None:
            return failed.returncode
        if deadline is not None and time.monotonic() > deadline:
            plant.send_signal(signal.SIGINT)
            return plant.wait(timeout=10)


def stop_processes(procs: list[subprocess.Popen], sig: int = signal.SIGINT,
                   timeout: float = 10.0) -> None:
    """Send ``sig`` to those still running, wait up to ``timeout`` for each, kill the rest."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(sig)
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
