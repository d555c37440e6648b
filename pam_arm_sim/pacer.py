"""The realtime plant's pacing: the wall-clock deadline of each step, catching up, skipping
ahead, and the states published late. No ROS here, and no clock of its own: every call is
given the time [ns, monotonic], so a test drives it with made-up times.

Step k is due at t0 + k·dt. A wake-up behind the grid makes every step due at once (so the
plant never drifts), unless it is more than ``catch_up`` steps behind (the machine stalled):
then it skips ahead to the last step due rather than racing through the backlog, counting the
steps skipped and keeping the grid. A state published more than ``late_ns`` after its
deadline is late.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Pacer"]

CATCH_UP = 100  #: steps; a wake-up later than this skips ahead instead of bursting
LATE_NS = 1_000_000  #: a state published this long after its deadline is late [ns]


@dataclass
class Pacer:
    """The deadline grid of a realtime run of step ``dt_ns`` [ns] (see the module docstring).

    :meth:`start` it at step 0; then, at each wake-up, :meth:`due` says how many steps to make
    and :meth:`published` counts each state published late. :meth:`wait_ns` says how long to
    sleep until the next deadline.
    """

    dt_ns: int
    catch_up: int = CATCH_UP
    late_ns: int = LATE_NS
    t0_ns: int = 0  #: the wall time of step 0 [ns], moved on by the steps skipped
    late: int = 0  #: states published more than ``late_ns`` after their deadline
    skipped: int = 0  #: steps skipped after a wake-up more than ``catch_up`` steps late

    def start(self, now_ns: int) -> None:
        """Step 0 is now."""
        self.t0_ns = now_ns

    def wait_ns(self, k: int, now_ns: int) -> int:
        """How long from ``now_ns`` until step k + 1 is due [ns]; 0 or less: it is due."""
        return self.t0_ns + (k + 1) * self.dt_ns - now_ns

    def due(self, k: int, now_ns: int) -> tuple[int, int]:
        """(steps to make now, steps skipped now) for a plant at step ``k``: every step due
        by ``now_ns``, or, more than :attr:`catch_up` behind, one step after skipping the
        others.
        """
        behind = (now_ns - self.t0_ns) // self.dt_ns - k
        if behind <= self.catch_up:
            return behind, 0
        skipped = behind - 1
        self.skipped += skipped
        self.t0_ns += skipped * self.dt_ns
        return 1, skipped

    def published(self, k: int, now_ns: int) -> bool:
        """Count the state of step ``k`` published at ``now_ns`` if it is late; says so."""
        late = now_ns - self.t0_ns - k * self.dt_ns > self.late_ns
        self.late += late
        return late
