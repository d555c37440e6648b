"""What the ROS tests share: a private context per test, spinning until a condition holds."""

from __future__ import annotations

import time
from typing import Callable

import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient


def params(**values) -> list[Parameter]:
    """parameter_overrides from keyword arguments; dots in ROS names are written as __."""
    return [Parameter(name.replace("__", "."), value=v) for name, v in values.items()]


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
