"""How the plant's loop is doing, as values: the gaps between its publications, the steps
the limit clipped, and what it says about them (the ``/diagnostics`` report, the progress
line, the line at the end of a run). No ROS here: the plant node hands in the times.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pam_arm_common.diagnostics import ERROR, OK, WARN, Report
from pam_arm_common.names import LOCKSTEP

__all__ = ["LoopStatus", "LoopStatistics"]


@dataclass(frozen=True)
class LoopStatus:
    """The plant's loop at one moment, as its reports tell it."""

    mode: str  #: ``realtime`` or ``lockstep``
    k: int  #: steps made
    t: float  #: sim time [s]
    late: int = 0  #: realtime states published late, so far
    skipped: int = 0  #: realtime steps skipped, so far
    safe: bool = False  #: in the safe state (no ΔP for ``command_timeout``)
    refused: int = 0  #: ΔP refused, so far (bad values and senders)
    refused_senders: tuple[str, ...] = ()  #: lockstep: nodes whose ΔP were refused
    early_wakeups: int = 0  #: lockstep: wake-ups that came before their ΔP
    started: bool = False
    finished: bool = False
    failed: bool = False  #: stopped on an error (the state left the physical range)

    @property
    def lockstep(self) -> bool:
        return self.mode == LOCKSTEP


@dataclass
class LoopStatistics:
    """What the plant's loop measures of itself over a run, and its reports."""

    saturated_steps: int = 0  #: steps whose command the limit clipped
    #: The longest wall time between two state publications [ns], and the sim time [s] of
    #: the state that ended it: a stall of the plant shows here, one of a subscriber not.
    longest_gap_ns: int = 0
    longest_gap_at: float = 0.0
    _last_publish_ns: int = 0
    # The report's period and the progress line's: (wall time [s], k[, late, skipped,
    # saturated]) at their last call.
    _reported: tuple = field(default=(0.0, 0, 0, 0, 0))
    _progressed: tuple = field(default=(0.0, 0))

    def begin(self, now: float) -> None:
        """The report's period and the progress line's start at ``now`` [s, wall], step 0."""
        self._reported = (now, 0, 0, 0, 0)
        self._progressed = (now, 0)

    def running(self, now: float) -> None:
        """The run starts at ``now`` [s, wall]: the progress line counts from there."""
        self._progressed = (now, 0)

    def published(self, now_ns: int, t: float) -> None:
        """A state of sim time ``t`` [s] went out at wall time ``now_ns`` [ns]."""
        if now_ns - self._last_publish_ns > self.longest_gap_ns and self._last_publish_ns:
            self.longest_gap_ns = now_ns - self._last_publish_ns
            self.longest_gap_at = t
        self._last_publish_ns = now_ns

    def report(self, now: float, status: LoopStatus, waiting_for) -> Report:
        """The loop's health since the last report, at wall time ``now`` [s]; ``waiting_for()``
        lists what the loop still waits for, asked only before the run starts.
        """
        then, k0, late0, skipped0, saturated0 = self._reported
        self._reported = (now, status.k, status.late, status.skipped, self.saturated_steps)
        steps = status.k - k0
        late, skipped = status.late - late0, status.skipped - skipped0
        r = Report(values={"mode": status.mode, "sim time [s]": f"{status.t:.3f}",
                           "steps/s": f"{steps / max(now - then, 1e-9):.0f}",
                           "late > 1 ms": late, "skipped": skipped, "safe state": status.safe,
                           "saturated steps": self.saturated_steps - saturated0,
                           "refused delta_p": status.refused,
                           "refused delta_p senders": len(status.refused_senders),
                           "wake-ups before their delta_p": status.early_wakeups,
                           "longest gap [ms]": f"{self.longest_gap_ns / 1e6:.1f}"})
        if status.failed:
            r.worse(ERROR, "stopped: the state left the physical range")
        elif status.finished:
            r.message = "done"
        elif status.safe:
            r.worse(ERROR, "safe state: no delta_p for command_timeout")
        elif not status.started:
            r.worse(WARN, "waiting for " + (", ".join(waiting_for()) or "the graph to match"))
        elif (status.lockstep or status.k == 0) and steps == 0:  # realtime: before its clock
            r.worse(WARN, f"{status.mode}: waiting for the delta_p answering t = {status.t:g} s")
        elif steps == 0:
            r.worse(ERROR, "realtime: no step made in the last period")
        elif skipped:
            r.worse(WARN, f"{skipped} steps skipped")
        elif steps and late > 0.01 * steps:
            r.worse(WARN, f"{100 * late / steps:.1f} % of states late > 1 ms")
        if status.refused_senders:
            r.worse(WARN, f"delta_p refused from {', '.join(sorted(status.refused_senders))}")
        if self.saturated_steps > saturated0 and r.level == OK:
            r.message = "saturated"
        return r

    def progress(self, now: float, status: LoopStatus, dt: float, dt_ns: int,
                 duration: float) -> str:
        """The progress line since the last one, at wall time ``now`` [s], of a run of step
        ``dt`` [s] (``dt_ns`` [ns]) and ``duration`` [s] (0: running on).
        """
        rate = (status.k - self._progressed[1]) / (now - self._progressed[0])
        self._progressed = (now, status.k)
        total = f" of {duration:g}" if duration else ""
        extra = f", {status.skipped} skipped" if status.skipped else ""
        extra += f", {status.late} late > 1 ms" if status.late else ""
        extra += ", SAFE STATE" if status.safe else ""
        if self.longest_gap_ns > 10 * dt_ns:
            extra += (f", longest gap between states {self.longest_gap_ns / 1e6:.0f} ms "
                      f"(before t = {self.longest_gap_at:.3f} s)")
        return (f"t = {status.t:.1f}{total} s, {rate:.0f} steps/s ({rate * dt:.1f}x real time)"
                + extra)

    def done(self, status: LoopStatus) -> str:
        """The line that ends a run."""
        late = (f"; {status.late} states published > 1 ms late, {status.skipped} steps skipped"
                if not status.lockstep else "")
        late += (f"; longest gap between two states {self.longest_gap_ns / 1e6:.1f} ms "
                 f"(before t = {self.longest_gap_at:g} s)")
        return f"done: {status.t:g} s of sim time in {status.k} steps" + late
