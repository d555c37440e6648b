"""What the test folders share, as fixtures: a private ROS context and executors, spinning
until a condition holds, one probe node, node processes that are always stopped, and a
parameter client that waits for its answers.

Every test process gets a DDS domain of its own, with discovery on this machine only,
before anything starts rclpy; child processes inherit it.
"""

from __future__ import annotations

import signal
import subprocess
import time
from collections import namedtuple
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rcl_interfaces.msg import Log
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from pam_arm import graph
from pam_arm_common.isolation import claim_domain
from pam_arm_common.names import CONTROLLER_STATE, DELTA_P, JOINT_STATES, STATE_FIELDS
from pam_arm_common.ros.qos import LOOP_QOS
from pam_arm_common.simtime import stamp_to_ns

__all__ = ["DOMAIN", "Answer", "Probe", "Processes", "RemoteParameters"]

DOMAIN = claim_domain()

#: One message of ``controller_state``, its fields by name (``answer.sta_z``).
Answer = namedtuple("Answer", STATE_FIELDS)

#: /rosout as rcl publishes it (transient local, depth 1000): a late subscriber still gets
#: what was said before it matched.
ROSOUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


# -- spinning ---------------------------------------------------------------------------------


def spin_until(executor, predicate: Callable[[], bool], timeout: float = 30.0) -> bool:
    """Spin until ``predicate()`` holds (checked after every slice of work) or ``timeout``
    seconds of wall time pass; returns whether it held. The timeout only bounds a hang: no
    test asserts on how long anything took."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def spin_all(executors, predicate: Callable[[], bool], timeout: float = 30.0) -> bool:
    """:func:`spin_until` over several executors, each given a slice in turn."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        for ex in executors:
            ex.spin_once(timeout_sec=0.0001)
    return True


def wait_heard_by(executors, user: Node, name: str) -> None:
    """Wait until the process that runs node ``name`` has answered a parameter request from a
    client made now. It has then matched every endpoint that this process made before (the
    discovery data of a participant arrive in the order its endpoints were made), e.g. a
    probe's subscriptions: nothing it publishes from now on is missed by the probe, and a
    plant counts the probe among the subscribers it waits for."""
    client = AsyncParameterClient(user, name)
    assert spin_all(executors, client.services_are_ready, timeout=30)
    # A server that has matched the request topic but not yet the response one drops its
    # answer ("failed to send response"): ask again until an answer comes.
    for _ in range(15):
        future = client.get_parameters(["use_sim_time"])  # every rclpy node has it
        if spin_all(executors, future.done, timeout=2):
            assert future.result().values
            return
    raise AssertionError(f"{name} never answered a parameter request")


def params(**values) -> list[Parameter]:
    """parameter_overrides from keyword arguments; dots in ROS names are written as __."""
    return [Parameter(name.replace("__", "."), value=v) for name, v in values.items()]


@pytest.fixture(name="spin_until", scope="session")
def _spin_until_fixture():
    """:func:`spin_until`: ``spin_until(executor, predicate, timeout=30) -> bool``."""
    return spin_until


@pytest.fixture(name="spin_all", scope="session")
def _spin_all_fixture():
    """:func:`spin_all`: ``spin_all(executors, predicate, timeout=30) -> bool``."""
    return spin_all


@pytest.fixture(name="wait_heard_by", scope="session")
def _wait_heard_by_fixture():
    """:func:`wait_heard_by`: ``wait_heard_by(executors, user, node_name)``."""
    return wait_heard_by


@pytest.fixture(name="params", scope="session")
def _params_fixture():
    """:func:`params`: ``params(law="sta", sta__gain=3.0)`` → parameter_overrides."""
    return params


# -- context and executors --------------------------------------------------------------------


@pytest.fixture
def context():
    """A private rclpy context, shut down after the test whatever happens."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _executor(context):
    ex = EventsExecutor(context=context)
    yield ex
    # A context's shutdown leaves its nodes in the graph until they are destroyed.
    for node in ex.get_nodes():
        node.destroy_node()
    ex.shutdown()


@pytest.fixture
def executor(context):
    yield from _executor(context)


@pytest.fixture
def second_executor(context):
    """Another executor on the test's context: nodes in it spin while the first one's pause."""
    yield from _executor(context)


# -- the probe --------------------------------------------------------------------------------


class Probe(Node):
    """What the graph publishes and says: states, controller answers, ΔP, and /rosout.

    ``states`` holds each stamp's first state (t [ns], q, q̇) in the order they came;
    ``received`` every state message, repeats included. A lockstep plant that waited more
    than a second (a loaded machine) sends the pending state again; such a repeat must be
    the very same state, which ``repeats_differ`` records. States without a position or a
    velocity (the bad ones a test sends) are left out.
    """

    def __init__(self, context, name: str = "probe", namespace: str | None = None):
        super().__init__(name, context=context, namespace=namespace)
        self.states: list[tuple[int, float, float]] = []
        self.received: list[tuple[int, float, float]] = []
        self.repeats_differ: list[int] = []
        self._first: dict[int, tuple[int, float, float]] = {}
        self.answers: list[Answer] = []
        self.commands: list[float] = []
        self.logs: list[tuple[str, int, str]] = []
        self.create_subscription(JointState, JOINT_STATES, self._on_state, LOOP_QOS)
        self.answer_sub = self.create_subscription(
            Float64MultiArray, CONTROLLER_STATE, lambda m: self.answers.append(Answer(*m.data)),
            LOOP_QOS)
        self.create_subscription(Float64, DELTA_P, lambda m: self.commands.append(m.data),
                                 LOOP_QOS)
        self.create_subscription(Log, "/rosout",
                                 lambda m: self.logs.append((m.name, m.level, m.msg)), ROSOUT_QOS)

    def _on_state(self, msg: JointState) -> None:
        if not (len(msg.position) and len(msg.velocity)):
            return
        state = (stamp_to_ns(msg.header.stamp), msg.position[0], msg.velocity[0])
        self.received.append(state)
        first = self._first.setdefault(state[0], state)
        if first is state:
            self.states.append(state)
        elif first != state:
            self.repeats_differ.append(state[0])

    def said(self, node: str, *words: str) -> list[str]:
        """Lines logged by ``node`` that contain every one of ``words``."""
        return [m for n, _, m in self.logs if n == node and all(w in m for w in words)]

    def field(self, name: str) -> np.ndarray:
        """One field of every answer so far, e.g. ``field("delta_p")``."""
        return np.array([getattr(a, name) for a in self.answers])

    def answered(self, start: int = 0, stop: int | None = None) -> list[int]:
        """The stamps [ns] of the states that answers ``start:stop`` answered."""
        return [round(a.t * 1e9) for a in self.answers[start:stop]]


@pytest.fixture
def make_probe(context):
    """``make_probe(name="probe", namespace=None)``: a :class:`Probe` on the test's context
    (made when called, so that a test decides what it is made before or after)."""
    return lambda name="probe", namespace=None: Probe(context, name, namespace)


# -- processes --------------------------------------------------------------------------------


class Processes:
    """The processes a test starts, all stopped at its end (:func:`pam_arm.graph.stop_processes`:
    SIGINT, then SIGKILL for any still there after ``timeout``)."""

    def __init__(self, folder: Path, timeout: float = 20.0):
        self.folder = folder
        self.timeout = timeout
        self.started: list[subprocess.Popen] = []

    def start(self, cmd: list[str], log: str | None = None, **popen) -> subprocess.Popen:
        """Start ``cmd``; with ``log``, its output goes to ``<log>.log`` in the test's folder
        (read it with :meth:`output`), else where ``popen``'s keywords say."""
        if log is None:
            proc = subprocess.Popen(cmd, **popen)
        else:
            with open(self.folder / f"{log}.log", "w") as out:
                proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, **popen)
        self.started.append(proc)
        return proc

    def output(self, log: str) -> str:
        return (self.folder / f"{log}.log").read_text()

    def stop(self, sig: int = signal.SIGINT) -> None:
        """Stop those still running (a test may stop them before it reads their output)."""
        graph.stop_processes(self.started, sig, timeout=self.timeout)


@pytest.fixture
def processes(tmp_path):
    """:class:`Processes` of the test, stopped at teardown whatever happened."""
    procs = Processes(tmp_path)
    try:
        yield procs
    finally:
        procs.stop()


# -- parameters of a running node -------------------------------------------------------------


class RemoteParameters:
    """Get and set a node's parameters over its standard services, spinning ``executor``
    until each answer comes."""

    def __init__(self, executor, user: Node, name: str):
        self.executor = executor
        self.client = AsyncParameterClient(user, name)
        assert spin_until(executor, self.client.services_are_ready, timeout=10), name

    def _call(self, future):
        assert spin_until(self.executor, future.done, timeout=10)
        return future.result()

    def set(self, values: dict, atomically: bool = False) -> list:
        """SetParametersResult of each value (one for all when ``atomically``)."""
        parameters = [Parameter(n, value=v) for n, v in values.items()]
        if atomically:
            return [self._call(self.client.set_parameters_atomically(parameters)).result]
        return self._call(self.client.set_parameters(parameters)).results

    def get(self, names) -> list:
        """The values of ``names`` as Python values."""
        values = self._call(self.client.get_parameters(list(names))).values
        return [parameter_value_to_python(v) for v in values]


@pytest.fixture
def remote_parameters(executor):
    """``remote_parameters(user, node_name)``: :class:`RemoteParameters` of that node, asked
    by node ``user`` (which must be in ``executor``), once its services are there."""
    return lambda user, name: RemoteParameters(executor, user, name)
