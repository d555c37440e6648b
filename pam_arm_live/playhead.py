"""The timeline of a bag played to Foxglove: where playback is in the bag as a function of
wall time, with play, pause, seek and speed as Foxglove's playback bar asks for them. No I/O
and no clock of its own: every call is given the wall time [ns], so it is tested as a value.
"""

from __future__ import annotations

import math

__all__ = ["Playhead"]


class Playhead:
    """Bag time [ns] ``at`` wall time [ns]: ``anchor`` at wall time ``since``, advancing at
    ``speed`` bag seconds per wall second while playing, held while paused, clamped to the
    bag's range ``start`` … ``end``.

    ``speed`` must be finite and > 0 (ValueError otherwise; the playhead keeps the old one).

    Parameters
    ----------
    start : int
        The bag's first time [ns].
    end : int
        The bag's last time [ns] (not before ``start``).
    speed : float
        Bag seconds per wall second.
    playing : bool
        Whether it plays from the start (else it is held at ``start``).
    wall : int
        The wall time [ns] of the start, when the playhead is at ``start``.
    """

    def __init__(self, start: int, end: int, speed: float = 1.0, playing: bool = False,
                 wall: int = 0) -> None:
        if end < start:
            raise ValueError(f"range {start} … {end} ns: the end is before the start")
        self.start, self.end = start, end
        self.speed = self._checked(speed)
        self.playing = playing
        self.anchor, self.since = start, wall

    @staticmethod
    def _checked(speed: float) -> float:
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"playback speed {speed}: must be finite and > 0")
        return float(speed)

    def at(self, wall: int) -> int:
        """The bag time [ns] at wall time ``wall``."""
        if not self.playing:
            return self.anchor
        return min(self.end, self.anchor + round((wall - self.since) * self.speed))

    def _rebase(self, wall: int) -> None:
        self.anchor, self.since = self.at(wall), wall

    def play(self, wall: int) -> None:
        self._rebase(wall)
        self.playing = True

    def pause(self, wall: int) -> None:
        self._rebase(wall)
        self.playing = False

    def seek(self, time: int, wall: int) -> int:
        """Move to bag time ``time`` (clamped to the range); returns where it went."""
        self.anchor, self.since = min(max(time, self.start), self.end), wall
        return self.anchor

    def set_speed(self, speed: float, wall: int) -> None:
        speed = self._checked(speed)
        self._rebase(wall)
        self.speed = speed

    def wait(self, time: int, wall: int) -> int | None:
        """Wall time [ns] from ``wall`` until bag time ``time`` is reached (≤ 0: it has);
        None while paused short of it (it is never reached).
        """
        ahead = time - self.at(wall)
        if ahead <= 0:
            return ahead
        if not self.playing:
            return None
        return math.ceil(ahead / self.speed)
