"""What the plant's loop says of itself, as values: the longest gap between two states, the
``/diagnostics`` report over each period, the progress line and the line that ends a run."""

from __future__ import annotations

from dataclasses import replace

from pam_arm_common.diagnostics import ERROR, OK, WARN
from pam_arm_sim.loop_statistics import LoopStatistics, LoopStatus

RUNNING = LoopStatus("realtime", k=0, t=0.0, started=True)


def statistics(now: float = 100.0) -> LoopStatistics:
    stats = LoopStatistics()
    stats.begin(now)
    return stats


def test_the_longest_gap_between_two_states_and_where_it_ended():
    stats = statistics()
    for now_ns, t in ((10_000_000, 0.0), (11_000_000, 0.001), (16_000_000, 0.002),
                      (17_000_000, 0.003)):
        stats.published(now_ns, t)
    assert (stats.longest_gap_ns, stats.longest_gap_at) == (5_000_000, 0.002)


def test_a_period_of_a_thousand_steps_on_time_is_ok():
    stats = statistics()
    report = stats.report(101.0, replace(RUNNING, k=1000, t=1.0, late=5), lambda: [])
    assert (report.level, report.message) == (OK, "OK")
    assert report.values["steps/s"] == "1000" and report.values["late > 1 ms"] == 5
    assert report.values["wake-ups before their delta_p"] == 0


def test_each_report_counts_its_own_period():
    stats = statistics()
    stats.report(101.0, replace(RUNNING, k=1000, t=1.0, late=5), lambda: [])
    report = stats.report(102.0, replace(RUNNING, k=2000, t=2.0, late=25), lambda: [])
    assert report.values["late > 1 ms"] == 20
    assert (report.level, report.message) == (WARN, "2.0 % of states late > 1 ms")


def test_the_levels_say_what_is_worst():
    stats = statistics()
    waiting = stats.report(101.0, LoopStatus("lockstep", 0, 0.0), lambda: ["a reference"])
    assert (waiting.level, waiting.message) == (WARN, "waiting for a reference")
    stalled = stats.report(102.0, replace(RUNNING, mode="lockstep", k=0, t=3.0), lambda: [])
    assert stalled.message == "lockstep: waiting for the delta_p answering t = 3 s"
    safe = stats.report(103.0, replace(RUNNING, safe=True), lambda: [])
    assert (safe.level, safe.message) == (ERROR, "safe state: no delta_p for command_timeout")
    refused = stats.report(104.0, replace(RUNNING, k=1000, refused_senders=("/b", "/a")),
                           lambda: [])
    assert (refused.level, refused.message) == (WARN, "delta_p refused from /a, /b")
    assert refused.values["refused delta_p senders"] == 2


def test_waiting_for_is_asked_only_before_the_run_starts():
    asked = []
    statistics().report(101.0, replace(RUNNING, k=1000), lambda: asked.append(1) or [])
    assert asked == []


def test_saturated_steps_of_the_period_say_so_when_all_else_is_well():
    stats = statistics()
    stats.saturated_steps = 10
    report = stats.report(101.0, replace(RUNNING, k=1000), lambda: [])
    assert (report.level, report.message, report.values["saturated steps"]) == (
        OK, "saturated", 10)


def test_the_progress_line_and_the_end_of_a_run():
    stats = statistics()
    stats.running(100.0)
    stats.published(1_000, 0.0)
    stats.published(21_001_000, 0.5)
    status = replace(RUNNING, k=2000, t=2.0, late=3, skipped=4)
    assert stats.progress(102.0, status, 0.001, 1_000_000, 60.0) == (
        "t = 2.0 of 60 s, 1000 steps/s (1.0x real time), 4 skipped, 3 late > 1 ms, longest gap "
        "between states 21 ms (before t = 0.500 s)")
    assert stats.done(status) == (
        "done: 2 s of sim time in 2000 steps; 3 states published > 1 ms late, 4 steps skipped; "
        "longest gap between two states 21.0 ms (before t = 0.5 s)")
    assert stats.done(replace(status, mode="lockstep")) == (
        "done: 2 s of sim time in 2000 steps; longest gap between two states 21.0 ms "
        "(before t = 0.5 s)")
