"""The timing of a replay: the timeline the player publishes on, with its ``/clock`` ticks,
and the bag read ahead by a thread so that decompressing a chunk does not make a message
late. No node here: :mod:`pam_arm_bag.replay` drives these.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from pam_arm_common.names import CLOCK
from pam_arm_common.ros.messages import topic_class
from pam_arm_common.simtime import ns_to_sec_nanosec

__all__ = ["Timeline", "Stopped", "prefetched"]


class Stopped(Exception):
    """Raised in the player when it is asked to stop."""


class Timeline:
    """The playback's timeline: message times relative to the start [ns of wall time], the
    start shifted by the time spent paused; ``clock_pub`` (None = no clock) ticks on it at
    ``clock_hz`` with the bag time ``first + rate × elapsed`` [ns].

    ``spin(seconds)`` waits; it is called only for waits longer than a few ms, so that the
    timing of the messages does not depend on it (the last ms is a plain sleep).
    """

    def __init__(self, first: int, rate: float, clock_pub: Any, clock_hz: float,
                 paused: Callable[[], bool], should_stop: Callable[[], bool],
                 spin: Callable[[float], Any]) -> None:
        self.first, self.rate = first, rate
        self.clock_pub = clock_pub
        self.clock_period = round(1e9 / clock_hz) if clock_pub is not None else 0
        self.paused = paused
        self.should_stop = should_stop
        self.spin = spin
        self.clock_msg = topic_class(CLOCK)()
        self.start = time.perf_counter_ns()
        self.next_clock = self.start

    def wait_until(self, due_rel: int) -> None:
        """Return once ``due_rel`` [ns] of playback has passed; Stopped when asked to stop."""
        perf = time.perf_counter_ns
        while True:
            if self.should_stop():
                raise Stopped
            if self.paused():
                before = perf()
                self.spin(0.05)
                shift = perf() - before
                self.start += shift
                self.next_clock += shift
                continue
            left = self.start + due_rel - perf()
            if left <= 0:
                return
            if left > 3_000_000:
                self.spin(min((left - 2_000_000) / 1e9, 0.05))
            else:
                time.sleep(left / 1e9)

    def lateness(self, due_rel: int) -> int:
        """How late [ns] it is now for what was due at ``due_rel``."""
        return time.perf_counter_ns() - self.start - due_rel

    def publish_clock_until(self, due_rel: int) -> None:
        """Publish each ``/clock`` tick due up to ``due_rel`` [ns], on time."""
        while self.clock_period and self.next_clock - self.start <= due_rel:
            rel = self.next_clock - self.start
            self.wait_until(rel)
            bag_ns = self.first + round(rel * self.rate)
            self.clock_msg.clock.sec, self.clock_msg.clock.nanosec = ns_to_sec_nanosec(bag_ns)
            self.clock_pub.publish(self.clock_msg)
            self.next_clock += self.clock_period


def prefetched(messages: Iterable[Any], should_stop: Callable[[], bool],
               depth: int = 50_000) -> Iterator[Any]:
    """The messages, read ahead by a thread: decompressing a chunk then happens while the
    player sleeps between messages, not in front of the next one. Raises Stopped when
    ``should_stop()`` while it waits for the reader, and whatever the reader raised.
    """
    box: queue.Queue = queue.Queue(maxsize=depth)
    done = object()
    failure: list[BaseException] = []
    halt = threading.Event()

    def produce() -> None:
        try:
            for item in messages:
                while not halt.is_set():
                    try:
                        box.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if halt.is_set():
                    return
        except BaseException as exc:  # handed to the consumer
            failure.append(exc)
        finally:
            box.put(done)

    thread = threading.Thread(target=produce, name="bag-reader", daemon=True)
    thread.start()
    try:
        while True:
            try:
                item = box.get(timeout=0.1)
            except queue.Empty:
                if should_stop():
                    raise Stopped from None
                continue
            if item is done:
                if failure:
                    raise failure[0]
                return
            yield item
    finally:
        halt.set()
        try:
            while True:
                box.get_nowait()
        except queue.Empty:
            pass
        thread.join(timeout=1.0)
