"""The recorder at 1 kHz and the replay's timing: prints figures, asserts nothing (not a test).

1. A source publishes the graph's five loop topics (joint_states, reference, delta_p,
   controller_state, /clock) at 1 kHz on a wall timer, with the graph's QoS, for
   ``--seconds`` (default 20, the issue's figure is 60); ``--graph`` records the real graph in
   realtime instead (plant, reference, controller as processes). The recorder
   (``pam-arm-record``) runs as a process of its own and is stopped with SIGINT.
   Figures: messages published vs recorded per topic (published = the source's counts, and
   independently the gaps in the publishers' sequence numbers stored in the bag), the
   recorder's CPU share (of one core, from /proc), bag size per minute of recording.
2. The bag is replayed (``pam-arm-replay``) into a subscriber that stamps each arrival with
   the middleware's receive time. Figures: timing error of the arrivals against the bag's
   log times (after removing the constant offset), p50/p99/max, and the replay's own
   lateness (publish time minus due time) as it reports it.

    .venv/bin/python benchmarks/recorder.py [--seconds 60] [--graph]

Runs on a ROS domain of its own, on this machine only.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pam_arm_common.isolation import claim_domain

# The source runs as a child of this script and must stay on the parent's domain.
DOMAIN = int(os.environ["ROS_DOMAIN_ID"]) if "--role" in sys.argv else claim_domain()

import numpy as np  # noqa: E402

from pam_arm_bag import BagReader  # noqa: E402

LOOP_TOPICS = ("/joint_states", "/reference", "/delta_p", "/controller_state", "/clock")
_TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a live process [s]."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS


# --- the source (run as a process of its own) ---------------------------------------------


def source(seconds: float) -> None:
    """Publish the five loop topics at 1 kHz once the recorder is matched; print counts."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from pam_arm_common.names import STATE_FIELDS
    from pam_arm_common.ros.qos import LOOP_QOS

    rclpy.init()
    node = rclpy.create_node("bench_source")
    pubs = {
        "/joint_states": node.create_publisher(JointState, "/joint_states", LOOP_QOS),
        "/reference": node.create_publisher(JointTrajectory, "/reference", LOOP_QOS),
        "/delta_p": node.create_publisher(Float64, "/delta_p", LOOP_QOS),
        "/controller_state": node.create_publisher(Float64MultiArray, "/controller_state",
                                                   LOOP_QOS),
        "/clock": node.create_publisher(Clock, "/clock", LOOP_QOS),
    }
    js = JointState(name=["elbow"], position=[0.0], velocity=[0.0], effort=[0.0])
    ref = JointTrajectory(joint_names=["elbow"], points=[JointTrajectoryPoint(
        positions=[0.0], velocities=[0.0], accelerations=[0.0])])
    dp = Float64()
    cs = Float64MultiArray(data=[0.0] * len(STATE_FIELDS))
    clock = Clock()
    counts = dict.fromkeys(pubs, 0)
    state = {"k": 0, "t0": None}
    steps = round(seconds * 1000)

    def tick() -> None:
        if state["t0"] is None:
            # the recorder subscribes /clock twice (its time source and the recording)
            if not all(p.get_subscription_count() >= (2 if t == "/clock" else 1)
                       for t, p in pubs.items()):
                return
            state["t0"] = time.monotonic()
            print("STARTED", flush=True)
        k = state["k"]
        if k >= steps:
            return
        sec, nsec = divmod(k * 1_000_000, 1_000_000_000)
        clock.clock.sec, clock.clock.nanosec = sec, nsec
        pubs["/clock"].publish(clock)
        js.header.stamp.sec, js.header.stamp.nanosec = sec, nsec
        js.position[0] = k * 1e-3
        pubs["/joint_states"].publish(js)
        ref.header.stamp.sec, ref.header.stamp.nanosec = sec, nsec
        ref.points[0].positions[0] = k * 1e-3
        pubs["/reference"].publish(ref)
        dp.data = float(k)
        pubs["/delta_p"].publish(dp)
        cs.data[0] = k * 1e-3
        pubs["/controller_state"].publish(cs)
        for t in counts:
            counts[t] += 1
        state["k"] = k + 1

    node.create_timer(0.001, tick)
    ex = EventsExecutor()
    ex.add_node(node)
    while state["k"] < steps:
        ex.spin_once(timeout_sec=0.1)
    wall = time.monotonic() - state["t0"]
    for p in pubs.values():  # every message acknowledged before the recorder is stopped
        p.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
    print("COUNTS", " ".join(f"{t}={n}" for t, n in counts.items()), f"wall={wall:.3f}",
          flush=True)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


# --- recording ----------------------------------------------------------------------------


def record_source(folder: Path, seconds: float) -> tuple[dict, float, float]:
    """(published counts, recorder CPU seconds, recorder wall seconds)."""
    rec = subprocess.Popen([sys.executable, "-m", "pam_arm_bag.recorder", "--ros-args",
                            "-p", f"output:={folder}"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    src = subprocess.Popen([sys.executable, __file__, "--role", "source", "--seconds",
                            str(seconds)], stdout=subprocess.PIPE, text=True)
    cpu0 = t0 = None
    line = ""
    for line in src.stdout:  # CPU over the publishing window only (not the start-up)
        if line.startswith("STARTED"):
            cpu0, t0 = cpu_seconds(rec.pid), time.monotonic()
        if line.startswith("COUNTS"):
            break
    cpu, wall = cpu_seconds(rec.pid) - (cpu0 or 0.0), time.monotonic() - (t0 or 0.0)
    src.wait(timeout=60)
    rec.send_signal(signal.SIGINT)
    rec.wait(timeout=60)
    if not line.startswith("COUNTS") or cpu0 is None:
        sys.exit("the source failed")
    published = {k: int(v) for k, v in re.findall(r"(/\w+)=(\d+)", line)}
    return published, cpu, wall


def record_graph(folder: Path, seconds: float) -> tuple[dict, float, float]:
    """The real graph in realtime, as processes, with the recorder; published counts are not
    known here (the sequence numbers tell the losses)."""
    from pam_arm.graph import commands

    params = {"pam_arm_sim": {"mode": "realtime", "duration": seconds}}
    cmds = commands(params, record=folder)
    procs = [subprocess.Popen(c, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for c in cmds]
    rec = procs[0]
    t0, cpu0 = time.monotonic(), cpu_seconds(rec.pid)
    procs[-1].wait(timeout=seconds * 3 + 120)  # the plant stops after `duration`
    cpu = cpu_seconds(rec.pid) - cpu0  # includes the recorder's start-up
    wall = time.monotonic() - t0
    for p in procs[:-1]:
        p.send_signal(signal.SIGINT)
    for p in procs[:-1]:
        p.wait(timeout=60)
    return {}, cpu, wall


def sequence_gaps(reader: BagReader, topic: str) -> tuple[int, int]:
    """(messages missing between the first and last sequence number, first sequence)."""
    seqs = np.array([m.sequence for m in reader.messages([topic], order="file")], dtype=np.int64)
    if len(seqs) == 0:
        return 0, 0
    seqs.sort()
    return int(seqs[-1] - seqs[0] + 1 - len(np.unique(seqs))), int(seqs[0])


# --- replay timing --------------------------------------------------------------------------


def replay_timing(folder: Path) -> tuple[np.ndarray, str]:
    """Arrival errors [ns] of every replayed loop message, and the replay's own report."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.subscription import Subscription

    from pam_arm_common.ros.messages import message_class

    with BagReader(folder) as r:
        topics = [t for t in LOOP_TOPICS if t in r.topics]
        types = {t: r.topics[t].type for t in topics}
        expected = {t: r.topics[t].message_count for t in topics}
        log_times = {t: [m.log_time for m in r.messages([t])] for t in topics}
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_sink", context=context)
    arrivals: dict[str, list[int]] = {t: [] for t in topics}
    for t in topics:
        # A light sink (EventsExecutor), so that it takes little CPU from the replay. This
        # EventsExecutor hands a "with info" callback one (msg, info) tuple (see
        # pam_arm_bag.recorder._Tap).
        def cb(msg_info, out=arrivals[t]):
            out.append(msg_info[1]["received_timestamp"])
        sub = node.create_subscription(message_class(types[t]), t, cb, 5000, raw=True)
        sub._callback_type = Subscription.CallbackType.WithMessageInfo
    ex = EventsExecutor(context=context)
    ex.add_node(node)
    rep = subprocess.Popen([sys.executable, "-m", "pam_arm_bag.replay", str(folder),
                            "--topics", *topics, "--wait-for-subscribers", "30"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    while rep.poll() is None:
        ex.spin_once(timeout_sec=0.05)
    deadline = time.monotonic() + 10
    while (sum(map(len, arrivals.values())) < sum(expected.values())
           and time.monotonic() < deadline):
        ex.spin_once(timeout_sec=0.01)
    out = rep.stdout.read()
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    # error of each arrival: its time since the first arrival minus its bag time since the
    # first message (the first arrival defines the offset; the median offset is removed)
    pairs = []
    for t in topics:
        got = arrivals[t]
        pairs += list(zip(log_times[t][:len(got)], got))
    pairs.sort()
    log = np.array([p[0] for p in pairs], dtype=np.int64)
    recv = np.array(sorted(p[1] for p in pairs), dtype=np.int64)
    err = (recv - recv[0]) - (log - log[0])
    err = err - int(np.median(err))
    lost = sum(expected.values()) - sum(map(len, arrivals.values()))
    report = next((ln for ln in out.splitlines() if "lateness" in ln), out.strip()[-200:])
    return err, f"{report.split(']: ')[-1]}; not received: {lost}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=20.0, help="recording length [s]")
    p.add_argument("--graph", action="store_true", help="record the real graph in realtime")
    p.add_argument("--role", default="bench", help=argparse.SUPPRESS)
    opts = p.parse_args()
    if opts.role == "source":
        source(opts.seconds)
        return
    work = Path(tempfile.mkdtemp(prefix="pam-arm-bench-"))
    folder = work / "bag"
    what = "the real graph (realtime, 3 processes)" if opts.graph else "a 1 kHz source"
    print(f"domain {DOMAIN}; recording {what} for {opts.seconds:g} s into {folder}")
    if opts.graph:
        published, cpu, wall = record_graph(folder, opts.seconds)
    else:
        published, cpu, wall = record_source(folder, opts.seconds)
    with BagReader(folder) as r:
        size = r.size
        duration = r.duration / 1e9
        print(f"\n{'topic':<20}{'published':>10}{'recorded':>10}{'seq gaps':>10}{'1st seq':>9}")
        for t in LOOP_TOPICS:
            if t not in r.topics:
                print(f"{t:<20}{published.get(t, '-'):>10}{'(none)':>10}")
                continue
            gaps, first = sequence_gaps(r, t)
            print(f"{t:<20}{published.get(t, '-'):>10}{r.topics[t].message_count:>10}"
                  f"{gaps:>10}{first:>9}")
        total_pub = sum(published.values())
        total_rec = sum(r.topics[t].message_count for t in LOOP_TOPICS if t in r.topics)
        if published:
            print(f"{'all five':<20}{total_pub:>10}{total_rec:>10}   lost: {total_pub - total_rec}")
        # Each loop topic has one publisher here; more means a stray process on this domain
        # (one that did not claim it), whose messages the figures above then include.
        crowded = [t for t in LOOP_TOPICS
                   if t in r.topics and len(r.topics[t].offered_qos_profiles) > 1]
        if crowded:
            print(f"WARNING: other publishers on {', '.join(crowded)} (domain {DOMAIN}): "
                  f"the figures are not this benchmark's alone")
        print(f"\nrecorder CPU: {cpu:.1f} s over {wall:.1f} s = {100 * cpu / wall:.1f} % of "
              f"one core ({os.cpu_count()} cores)")
        print(f"bag: {size / 1e6:.2f} MB for {duration:.1f} s of messages = "
              f"{size / 1e6 / max(duration, 1e-9) * 60:.1f} MB per minute "
              f"({r.message_count} messages)")
    err, report = replay_timing(folder)
    a = np.abs(err) / 1e3
    print(f"\nreplay: {len(err)} arrivals; timing error vs the bag |e|: "
          f"p50 {np.percentile(a, 50):.0f} µs, p99 {np.percentile(a, 99):.0f} µs, "
          f"max {a.max():.0f} µs")
    print(f"replay's own report: {report}")


if __name__ == "__main__":
    main()
