"""What the ROS tests share: a private context per test, spinning until a condition holds."""

from __future__ import annotations

import time
from typing import Callable

import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter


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


@pytest.fixture
def context():
    """A private rclpy context, shut down after the test whatever happens."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def executor(context):
    ex = EventsExecutor(context=context)
    yield ex
    # A context's shutdown leaves its nodes in the graph until they are destroyed.
    for node in ex.get_nodes():
        node.destroy_node()
    ex.shutdown()
