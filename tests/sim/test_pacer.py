"""The realtime pacer alone, on made-up times [ns]: step k is due at t0 + k·dt, a late
wake-up makes every step due, one more than ``catch_up`` behind skips ahead keeping the grid,
and a state published more than 1 ms after its deadline is counted late."""

from __future__ import annotations

from pam_arm_sim.pacer import Pacer

MS = 1_000_000
T0 = 5_000 * MS


def started(**kwargs) -> Pacer:
    pacer = Pacer(dt_ns=MS, **kwargs)
    pacer.start(T0)
    return pacer


def test_each_step_is_due_on_the_grid():
    pacer = started()
    assert pacer.wait_ns(0, T0) == MS  # step 1 is due a dt after step 0
    assert pacer.wait_ns(0, T0 + 400_000) == 600_000
    assert pacer.due(0, T0 + MS) == (1, 0)
    assert pacer.due(1, T0 + MS + 999_999) == (0, 0)  # step 2 not yet due


def test_a_late_wake_up_catches_up_every_step_due():
    pacer = started()
    assert pacer.due(3, T0 + 10 * MS + 1) == (7, 0)
    assert pacer.skipped == 0 and pacer.t0_ns == T0


def test_far_too_late_skips_ahead_and_keeps_the_grid():
    pacer = started(catch_up=100)
    assert pacer.due(0, T0 + 100 * MS) == (100, 0)  # exactly catch_up behind: caught up
    steps, skipped = pacer.due(0, T0 + 250 * MS + 3)
    assert (steps, skipped, pacer.skipped) == (1, 249, 249)
    assert pacer.t0_ns == T0 + 249 * MS  # the grid moved by whole steps
    assert pacer.wait_ns(1, T0 + 250 * MS + 3) == MS - 3
    assert pacer.due(1, T0 + 500 * MS) == (1, 249)  # 251 steps from the moved t0, at step 1
    assert pacer.skipped == 249 + 249


def test_a_state_published_more_than_a_millisecond_late_is_counted():
    pacer = started()
    assert not pacer.published(1, T0 + MS + MS)  # exactly 1 ms late: on time
    assert pacer.published(1, T0 + MS + MS + 1)
    assert pacer.published(2, T0 + 5 * MS)
    assert pacer.late == 2
