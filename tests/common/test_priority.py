"""``realtime_priority``: SCHED_FIFO for the plant's pacer and the controller's receive path,
on by default where the system permits it, one clear log line either way. The system call is
patched: nothing here changes a thread's priority or times anything."""

from __future__ import annotations

import os
import threading

import pytest

from pam_arm_common.ros import realtime
from pam_arm_common.ros.process import StartupError
from pam_arm_common.ros.realtime import realtime_priority
from pam_arm_common.schema import spec
from pam_arm_control.law import ControllerConfig
from pam_arm_control.node import ControllerNode
from pam_arm_sim.node import PlantNode
from pam_arm_sim.plant import PlantConfig


class _Logger:
    def __init__(self):
        self.lines: list[tuple[str, str]] = []

    def info(self, text, **_):
        self.lines.append(("info", text))

    def warn(self, text, **_):
        self.lines.append(("warn", text))


class _Node:
    def __init__(self):
        self.logger = _Logger()

    def get_logger(self):
        return self.logger


@pytest.fixture
def syscalls(monkeypatch):
    """os.sched_setscheduler recorded, not made; ``fail`` set to an OSError makes it raise."""
    calls = []
    state = {"fail": None}

    def setscheduler(tid, policy, param):
        if state["fail"] is not None and policy & os.SCHED_FIFO:
            raise state["fail"]
        calls.append((tid, policy, param.sched_priority))

    monkeypatch.setattr(realtime.os, "sched_setscheduler", setscheduler)
    monkeypatch.setattr(realtime.os, "sched_getscheduler", lambda tid: os.SCHED_OTHER)
    monkeypatch.setattr(realtime.os, "sched_getparam", lambda tid: os.sched_param(0))
    return calls, state


def test_permitted_the_threads_run_fifo_said_once_and_can_be_put_back(syscalls):
    calls, _ = syscalls
    node = _Node()
    restore = realtime_priority(node, 50, "realtime pacer", [11, 12])
    assert calls == [(11, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, 50),
                     (12, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, 50)]
    assert node.logger.lines == [("info", "realtime pacer: SCHED_FIFO priority 50")]
    restore()
    assert calls[2:] == [(11, os.SCHED_OTHER, 0), (12, os.SCHED_OTHER, 0)]


def test_not_permitted_said_clearly_and_the_node_carries_on(syscalls):
    calls, state = syscalls
    state["fail"] = PermissionError(1, "Operation not permitted")
    node = _Node()
    assert realtime_priority(node, 50, "realtime pacer") is None
    assert calls == []
    assert node.logger.lines == [("warn", "realtime pacer: SCHED_FIFO priority 50 not permitted "
                                  "([Errno 1] Operation not permitted); running at normal "
                                  "priority")]


def test_zero_leaves_the_priority_alone_and_says_so(syscalls):
    calls, _ = syscalls
    node = _Node()
    assert realtime_priority(node, 0, "receive path") is None
    assert calls == []
    assert node.logger.lines == [("info", "receive path: normal priority (realtime_priority = 0)")]


@pytest.mark.parametrize("config", [PlantConfig, ControllerConfig])
def test_the_parameter_is_declared_with_its_range(config):
    entry = spec(config, "realtime_priority")
    assert (entry.default, entry.low, entry.high, entry.read_only) == (50, 0, 99, True)
    for bad in (-1, 100, 2.5):
        with pytest.raises(ValueError, match="realtime_priority"):
            entry.validate(bad)


@pytest.mark.parametrize("node_class", [PlantNode, ControllerNode])
def test_a_start_value_out_of_range_is_refused(context, params, node_class):
    with pytest.raises(StartupError, match="realtime_priority"):
        node_class(context=context, parameter_overrides=params(realtime_priority=100))


def test_the_pacer_raises_every_thread_and_the_plant_lowers_them_when_destroyed(
        context, params, syscalls, monkeypatch):
    calls, _ = syscalls
    plant = PlantNode(context=context, parameter_overrides=params(realtime_priority=70))
    logger = _Logger()
    monkeypatch.setattr(plant, "get_logger", lambda: logger)
    monkeypatch.setattr("pam_arm_sim.node.process_threads", lambda: [201, 202])
    plant._stop_pacing.set()  # the loop ends at once: only its start runs
    plant._pace()
    fifo = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
    assert calls == [(201, fifo, 70), (202, fifo, 70)]
    assert logger.lines == [("info", "realtime pacer (every thread): SCHED_FIFO priority 70")]
    plant.destroy_node()
    assert calls[2:] == [(201, os.SCHED_OTHER, 0), (202, os.SCHED_OTHER, 0)]


def test_the_controller_raises_its_receive_path_in_realtime_and_lowers_it_when_destroyed(
        context, syscalls, monkeypatch):
    calls, _ = syscalls
    controller = ControllerNode(context=context)
    monkeypatch.setattr("pam_arm_control.node.process_threads", lambda: [101, 102])
    controller._follow("lockstep", "/pam_arm_sim", "")
    assert calls == []  # lockstep runs as fast as it can: never at realtime priority
    controller._follow("realtime", "/pam_arm_sim", "")
    controller._follow("realtime", "/pam_arm_sim", "")  # a new run: once is enough
    fifo = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
    assert calls == [(101, fifo, 50), (102, fifo, 50)]
    controller.destroy_node()
    assert calls[2:] == [(101, os.SCHED_OTHER, 0), (102, os.SCHED_OTHER, 0)]


def test_process_threads_are_this_process_s_the_middleware_s_included(context):
    from rclpy.node import Node

    node = Node("priority_probe", context=context)  # a participant: its threads exist
    try:
        tids = realtime.process_threads()
        names = {open(f"/proc/self/task/{t}/comm").read().strip() for t in tids}
        assert threading.get_native_id() in tids
        assert any(n.startswith(("dds.shm.", "dds.udp.")) for n in names)
    finally:
        node.destroy_node()
