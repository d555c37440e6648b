"""Realtime scheduling of a node's threads: SCHED_FIFO priority, the threads of the process, and
a garbage collector that keeps out of the 1 kHz path.
"""

from __future__ import annotations

import gc
import os
import threading
from collections.abc import Callable, Iterable
from typing import Any

from rclpy.node import Node

__all__ = ["realtime_priority", "process_threads", "settle_garbage_collector"]


def process_threads() -> list[int]:
    """Native ids of every thread of this process (the middleware's included).

    What a loop raises to SCHED_FIFO, not its own thread alone: a FIFO thread that waits in
    the middleware (a publish) on a lock that a thread of normal priority holds spins at its
    priority, and that thread runs only when the kernel's RT throttling lets it: whole seconds
    with the CPUs busy (benchmarks/restart.py: 2-3 s stalls of the plant's publications).
    """
    return [int(tid) for tid in os.listdir("/proc/self/task")]


def realtime_priority(node: Node, priority: int, what: str,
                      threads: Iterable[int] | None = None) -> Callable[[], None] | None:
    """Run ``threads`` (native ids; default the calling thread) under SCHED_FIFO at
    ``priority``, as ros2_control's controller manager runs its update loop, and log once
    which happened. 0 leaves them at normal priority. Where the system does not permit it
    (no CAP_SYS_NICE, no rtprio limit) the node says so and carries on at normal priority.

    Returns a function that puts them back as they were (None when nothing changed): a node
    that raised a thread it does not own (an executor's) lowers it again when destroyed.
    Processes started from these threads begin at normal priority (SCHED_RESET_ON_FORK).
    """
    log = node.get_logger()
    if priority <= 0:
        log.info(f"{what}: normal priority (realtime_priority = 0)")
        return None
    ids = list(threads) if threads is not None else [threading.get_native_id()]
    saved: dict[int, tuple[int, Any]] = {}

    def restore() -> None:
        for tid, (policy, param) in saved.items():
            try:
                os.sched_setscheduler(tid, policy, param)
            except OSError:  # the thread is gone
                pass

    try:
        for tid in ids:
            try:
                before = os.sched_getscheduler(tid), os.sched_getparam(tid)
                os.sched_setscheduler(tid, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                                      os.sched_param(priority))
            except ProcessLookupError:  # a thread that ended since it was listed
                continue
            saved[tid] = before
    except (OSError, AttributeError) as exc:  # AttributeError: no sched_* on this OS
        restore()
        log.warn(f"{what}: SCHED_FIFO priority {priority} not permitted ({exc}); running at "
                 "normal priority")
        return None
    log.info(f"{what}: SCHED_FIFO priority {priority}")
    return restore


def settle_garbage_collector() -> None:
    """Collect once and freeze what exists: the cyclic collector then no longer walks the
    hundred thousand objects of rclpy, numpy and the rest on the 1 kHz path, a pause that
    otherwise makes a realtime step late now and then.
    """
    gc.collect()
    gc.freeze()
