"""The main() of every pam-arm process: :func:`run` inits rclpy, builds the process's nodes,
spins them and always cleans up; :class:`StartupError` is a node that cannot start, said in one
line.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from pam_arm_common.ros.internals import RCLError, UnknownROSArgsError
from pam_arm_common.ros.realtime import settle_garbage_collector

__all__ = ["StartupError", "run"]


class StartupError(Exception):
    """A node cannot start (e.g. a bad parameter in YAML); the message is one line for the user."""



def _drain(executor, quiet: float = 0.05, limit: float = 1.0) -> None:
    """Handle what is still in flight (the last answer of a run, on its way to a recorder in
    this process) until nothing has come for ``quiet`` seconds, at most ``limit``.
    """
    deadline = time.monotonic() + limit
    last = time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - last < quiet:
        before = time.monotonic()
        executor.spin_once(timeout_sec=quiet)
        if time.monotonic() - before < quiet:  # something was handled
            last = time.monotonic()


def _flush(nodes: list[Node], limit: float = 2.0) -> None:
    """Wait (at most ``limit`` seconds in all) until every reliable sample published is
    acknowledged: a process that exits at once takes the last states of a run with it, out of
    reach of a recorder or plot in another process that had not acknowledged them yet.
    """
    deadline = time.monotonic() + limit
    for node in nodes:
        for publisher in node.publishers:
            left = deadline - time.monotonic()
            if left <= 0 or not publisher.wait_for_all_acked(Duration(seconds=left)):
                return


def run(build: Callable[[rclpy.Context], list[Node]], args: list[str] | None = None) -> int:
    """The main() of a pam-arm process: init, build its nodes, spin, and always clean up.

    Spins an :class:`EventsExecutor` until SIGINT or SIGTERM, or until a node that has a
    ``finished`` future completes it (e.g. the plant after ``duration``). Signals are caught
    in Python (rclpy's own handler is off) so that the nodes' ``close()``, if any, runs: a
    recorder then writes a valid bag. A :class:`StartupError` prints one line and returns 2;
    otherwise the exit code is the largest ``exit_code`` attribute of the nodes (0 if none).
    """
    context = rclpy.Context()
    try:
        rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:  # e.g. a --params-file that is missing or not YAML
        text = str(exc).split(", at /")[0].removeprefix("failed to initialize rcl: ")
        print(f"error: {text}", file=sys.stderr)
        return 2
    except UnknownROSArgsError as exc:  # e.g. --help written after --ros-args
        print(f"error: not ROS arguments after --ros-args: {exc} (they take -p NAME:=VALUE, "
              "--params-file FILE, -r FROM:=TO; --help comes before --ros-args)", file=sys.stderr)
        return 2
    stop = Future()

    def on_signal(signum, frame):
        if not stop.done():
            stop.set_result(signal.Signals(signum).name)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes: list[Node] = []
    code = 0
    try:
        nodes = build(context)
        finishing = [n.finished for n in nodes if isinstance(getattr(n, "finished", None), Future)]
        for f in finishing:
            f.add_done_callback(lambda _: stop.done() or stop.set_result("finished"))
        executor = EventsExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        settle_garbage_collector()
        # Short slices, so that Python runs the signal handler between them.
        while not stop.done() and context.ok():
            executor.spin_until_future_complete(stop, timeout_sec=0.1)
        if stop.result() == "finished":
            _drain(executor)
            _flush(nodes)
        # A node that finished on an error (or a client whose answer says no) says so here.
        code = max([getattr(n, "exit_code", 0) for n in nodes], default=0)
    except StartupError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code
