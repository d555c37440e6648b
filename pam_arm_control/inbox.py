"""The controller's inbox: the states waiting for an answer, the references to answer them
with, and the rules on stamps that keep one bad message from stopping the loop. No ROS here.

Anyone can publish on ``joint_states``, so no one message may change what follows:

* a state stamped further ahead of the node's clock than two steps (1 ms at the least,
  :data:`AHEAD_NS` until the step is known; ``/clock`` may come a step after its state) is
  refused: kept, it would make every real state "older than the newest";
* a state with the stamp of one waiting or answered is the plant's repeat after a wait (let
  pass, said nothing);
* a state older than the newest (lockstep: the newest answered) is a new run when the plant's
  clock went back (checked then against the clock that went back), and refused otherwise;
* realtime: a newer state makes an unanswered one needless; lockstep: every one waits, in
  stamp order (a stray state, one stamped between the plant's own stamps by some other
  publisher, takes its place among the plant's when within the clock's tolerance), at most
  :data:`KEEP` of them.

A state is answered with the reference stamped for it (lockstep) or the newest one not newer
than it (realtime); references older than the one used are dropped. References come in the
order of their stamps (the reference node follows ``/clock``; a replay, its bag), so in
lockstep a waiting state with none of its own while a state behind it has one will never have
one: it was a stray between the plant's stamps (or its reference was lost), and it is dropped,
or the states behind it would wait for ever. (A stray reference far ahead drops nothing: it
is no waiting state's.)
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from itertools import islice
from typing import NamedTuple

from pam_arm_common.simtime import seconds
from pam_arm_control.inputs import Refused

__all__ = ["Inbox", "Answer", "KEEP", "AHEAD_NS"]

KEEP = 2000  #: states waiting, and references held for them (2 s at 1 kHz)
AHEAD_NS = 100_000_000  #: the furthest a state may run ahead of the clock [ns]


class Taken(NamedTuple):
    """What became of a state."""

    refused: list[Refused]  #: inputs refused on the way (the state may be one of them)
    waiting: bool = False  #: the state waits for its answer (not refused, not a repeat)
    new_run: bool = False  #: it starts a new run (the inbox was emptied for it)
    alone: bool = False  #: no other state waits with it: a wait for an answer starts now


class Answer(NamedTuple):
    """A state and the reference to answer it with."""

    t_ns: int  #: the state's stamp
    q: float
    qdot: float
    ref_ns: int  #: the reference's stamp (older than the state's in realtime)
    ref: tuple  #: (q_d, q̇_d, q̈_d)


class Inbox:
    """States and references of one controller (see the module docstring)."""

    def __init__(self) -> None:
        self.pending: deque = deque()  #: states to answer, oldest first: (t_ns, q, q̇)
        self.references: dict[int, tuple] = {}  #: stamp [ns] → (q_d, q̇_d, q̈_d)
        self.last_ns: int | None = None  #: stamp of the last state answered
        self.step_ns = 0  #: between the last two states answered [ns]; 0 = not known yet
        self.clock_ns = 0  #: the node's clock when last read [ns]; 0 = read it again

    def ahead_ns(self) -> int:
        """How far a state may run ahead of the last clock reading: two steps once the step
        is known (/clock may come a step after its state), 1 ms at the least, at most
        :data:`AHEAD_NS`.
        """
        return min(AHEAD_NS, max(2 * self.step_ns, 1_000_000)) if self.step_ns else AHEAD_NS

    def take_state(self, t_ns: int, q: float, qdot: float, lockstep: bool,
                   clock: Callable[[], int], new_run: Callable[[int], bool]) -> Taken:
        """Take the state (t [ns], q, q̇) of a finite q and q̇. ``clock()`` reads the node's
        clock [ns], asked only when the stamp runs ahead of the last reading (not on every
        state of the 1 kHz path); ``new_run(t_ns)`` says whether a state not newer than the
        newest starts a new run.
        """
        if t_ns > self.clock_ns + self.ahead_ns():
            self.clock_ns = clock()
            if t_ns > self.clock_ns + self.ahead_ns():
                return Taken([self._ahead(t_ns)])
        pending = self.pending
        if t_ns == self.last_ns or (pending and t_ns <= pending[-1][0]
                                    and any(p[0] == t_ns for p in pending)):
            return Taken([])  # the plant sent a state again after a wait
        # Lockstep: whatever waits is answered in stamp order, so only an answered stamp is
        # behind it; realtime: only the newest state counts.
        newest = self.last_ns if lockstep or not pending else pending[-1][0]
        started = False
        if newest is not None and t_ns < newest:
            if not new_run(t_ns):
                return Taken([Refused("state stamp", f"joint_states stamped {seconds(t_ns):g} s, "
                                      f"before the newest {seconds(newest):g} s")])
            # Checked again against the clock that went back: the last reading was the old run's.
            self.clock_ns = clock()
            if t_ns > self.clock_ns + self.ahead_ns():
                return Taken([self._ahead(t_ns)])
            self._new_run(t_ns)
            started = True
        refused: list[Refused] = []
        alone = not pending
        if not lockstep:
            pending.clear()
        elif len(pending) >= KEEP:
            refused.append(Refused("state backlog", f"more than {KEEP} states waiting for their "
                                   "references: dropped the oldest"))
            pending.popleft()
        if pending and t_ns < pending[-1][0]:  # a stray ahead waits: in stamp order
            pending.insert(next(i for i, p in enumerate(pending) if p[0] > t_ns), (t_ns, q, qdot))
        else:
            pending.append((t_ns, q, qdot))
        return Taken(refused, True, started, alone)

    def _ahead(self, t_ns: int) -> Refused:
        return Refused("state stamp", f"joint_states stamped {seconds(t_ns):g} s, ahead of this "
                       f"node's clock ({seconds(self.clock_ns):g} s)")

    def take_reference(self, t_ns: int, values: tuple) -> None:
        """Keep the reference (q_d, q̇_d, q̈_d) of finite values stamped ``t_ns``."""
        refs = self.references
        refs[t_ns] = values
        if len(refs) > KEEP:
            del refs[next(iter(refs))]

    def next_answer(self, lockstep: bool) -> Answer | Refused | None:
        """The oldest waiting state with its reference, taken out of the inbox (or, lockstep,
        refused: no reference will come for it); None while it waits for one (lockstep: the
        reference stamped for it; realtime: any not newer).
        """
        if not self.pending:
            return None
        refs = self.references
        t_ns, q, qdot = self.pending[0]
        ref_ns, ref = t_ns, refs.get(t_ns)
        if ref is None and lockstep:
            later = next((p[0] for p in islice(self.pending, 1, None) if p[0] in refs), None)
            if later is None:
                return None
            self.pending.popleft()
            return Refused("state stamp", f"joint_states stamped {seconds(t_ns):g} s: no "
                           f"reference for it, and the state at {seconds(later):g} s has one")
        if ref is None:
            older = [s for s in refs if s <= t_ns]
            if not older:
                return None
            ref_ns = max(older)
            ref = refs[ref_ns]
        self.pending.popleft()
        return Answer(t_ns, q, qdot, ref_ns, ref)

    def answered(self, a: Answer) -> float:
        """Mark ``a`` answered (the references before its own are dropped); returns dt [s]
        since the state answered before it, 0 for the first of a run.
        """
        dt = 0.0
        if self.last_ns is not None:
            self.step_ns = a.t_ns - self.last_ns
            dt = seconds(self.step_ns)
        self.last_ns = a.t_ns
        for stamp in [s for s in self.references if s < a.ref_ns]:
            del self.references[stamp]
        return dt

    def restart(self) -> None:
        """As at a clean start: the next answer is the first of a run (dt = 0)."""
        self.last_ns = None

    def _new_run(self, t_ns: int) -> None:
        self.pending.clear()
        self.references = {k: v for k, v in self.references.items() if k <= t_ns}
        self.last_ns = None
        self.step_ns = 0
