"""A one-shot command-line client as a node (``pam-arm param``, ``pam-arm lifecycle``): it waits
for a running node's services, asks, prints the answer, and finishes with the command's exit
code, run by the shared :func:`pam_arm_common.ros.process.run`.
"""

from __future__ import annotations

import os
import sys
import time
import traceback

from rclpy.node import Node
from rclpy.task import Future

from pam_arm_common.ros.clocks import wall_timer

__all__ = ["ClientNode"]


class ClientNode(Node):
    """Waits (at most ``timeout`` s) until :meth:`_ready`, then calls :meth:`_ask` once; a
    subclass ends with :meth:`_finish`. ``finished`` completes then, ``exit_code`` is the
    command's (1 until an answer says otherwise: an interrupted client did not succeed).

    ``awaited`` names what is waited for in the error when node ``remote`` never answers.
    """

    awaited = "services"

    def __init__(self, command: str, remote: str, timeout: float = 5.0, **kwargs) -> None:
        super().__init__(f"pam_arm_{command}_{os.getpid()}", start_parameter_services=False,
                         **kwargs)
        self.finished = Future()
        self.exit_code = 1
        self._remote, self._timeout = remote, timeout
        self._deadline = time.monotonic() + timeout
        self._asked = False
        self._timer = wall_timer(self, 0.02, self._poll)

    def _ready(self) -> bool:
        """Whether the remote node's services are there."""
        raise NotImplementedError

    def _ask(self) -> None:
        """Send the first request."""
        raise NotImplementedError

    def _poll(self) -> None:
        if self.finished.done():
            return
        if not self._asked and self._ready():
            self._asked = True
            self._ask()
        elif time.monotonic() > self._deadline:
            what = ("did not answer" if self._asked else
                    f"not found: its {self.awaited} did not answer")
            self._finish(1, f"error: node {self._remote} {what} within {self._timeout:g} s")

    def _finish(self, code: int, text: str = "") -> None:
        """Print ``text`` (to stderr when ``code`` is not 0) and end with ``code``."""
        if text:
            print(text, file=sys.stderr if code else sys.stdout)
        self.exit_code = code
        self._timer.cancel()
        self.finished.set_result(code)

    def _then(self, future: Future, handle) -> None:
        """Call ``handle(answer)`` when ``future`` completes, unless the client has finished.

        ``handle`` runs as a task of the executor, and rclpy 7.1.6's EventsExecutor crashes
        the process (a segmentation fault, no Python traceback) on an exception raised in a
        task: whatever ``handle`` raises is printed here and ends the command with code 1.
        """

        def done(f: Future) -> None:
            if self.finished.done():
                return
            try:
                handle(f.result())
            except Exception:  # a bug of this client: shown as one, not a crash
                traceback.print_exc()
                self._finish(1)

        future.add_done_callback(done)
