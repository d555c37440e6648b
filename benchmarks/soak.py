"""Soak: the graph in realtime as separate processes for minutes; prints figures, asserts
nothing (not a test).

The plant (``mode: realtime``, ``duration`` = the soak's length), the reference and the
controller (STA) run as processes, as a user starts them, with the recorder
(``pam-arm-record``) when ``pam_arm_bag/recorder.py`` is there and imports; a probe in this
process subscribes the five loop topics too. Figures:

* **messages lost**, per topic: published (the plant's own step count for ``joint_states``
  and ``/clock``; for every topic also the highest DDS publication sequence number seen,
  which counts the writer's messages since its first) against what the probe received and
  what the bag holds, from each one's first message on; a receiver that matched a writer
  only after its first messages (discovery at start-up) is shown as "late by" that many,
  apart from the losses;
* **RSS growth** of each node process (``VmRSS`` of ``/proc/<pid>/status``, sampled every few
  seconds), from the end of the warm-up to the end of the run, and its maximum (target:
  growth < 5 MB);
* **late steps**: states the plant published more than 1 ms after their wall-clock deadline
  and steps it skipped after a stall (the plant counts both and logs them when done), and any
  safe-state entry (no ΔP for ``command_timeout``);
* the CPU share of each process.

    .venv/bin/python benchmarks/soak.py                 # 10 minutes
    .venv/bin/python benchmarks/soak.py --minutes 2.5   # shorter
    .venv/bin/python benchmarks/soak.py --no-record     # without the recorder

Runs on a ROS domain of its own, on this machine only.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

from pam_arm_common.isolation import claim_domain

DOMAIN = claim_domain()

import rclpy  # noqa: E402  (after the domain is claimed)
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.subscription import Subscription  # noqa: E402
from rclpy.task import Future  # noqa: E402
from sameio import cpu_seconds  # noqa: E402  (benchmarks/, beside this script)

from pam_arm import graph  # noqa: E402
from pam_arm_common.ros.messages import message_class  # noqa: E402
from pam_arm_common.ros.qos import LOOP_QOS  # noqa: E402

LOOP_TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/reference": "trajectory_msgs/msg/JointTrajectory",
    "/delta_p": "std_msgs/msg/Float64",
    "/controller_state": "std_msgs/msg/Float64MultiArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}
RSS_TARGET_MB = 5.0
#: The probe's own history: deep enough (10 s at 1 kHz) that a stall of this process on a
#: busy machine loses nothing here, so that what it misses was lost on the way.
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


def rss_kb(pid: int) -> int | None:
    """VmRSS of a live process [kB], None once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


class _Count:
    """A raw "with message info" callback that counts and keeps the sequence numbers' range
    (the EventsExecutor hands it one (bytes, info) tuple; see pam_arm_bag.recorder._Tap)."""

    __slots__ = ("count", "first", "last")

    def __init__(self) -> None:
        self.count, self.first, self.last = 0, None, 0

    def __call__(self, msg, info=None) -> None:
        if info is None and type(msg) is tuple:
            msg, info = msg
        self.count += 1
        seq = info["publication_sequence_number"]
        if self.first is None or seq < self.first:
            self.first = seq
        if seq > self.last:
            self.last = seq


def recorder_available() -> tuple[bool, str]:
    """Whether pam_arm_bag.recorder is there and imports, and why not."""
    if importlib.util.find_spec("pam_arm_bag.recorder") is None:
        return False, "pam_arm_bag/recorder.py does not exist"
    try:
        importlib.import_module("pam_arm_bag.recorder")
        importlib.import_module("pam_arm_bag")
    except Exception as exc:  # noqa: BLE001  (any failure means: run without it)
        return False, f"pam_arm_bag.recorder does not import: {type(exc).__name__}: {exc}"
    return True, ""


def spin_for(executor, seconds: float) -> None:
    """Handle what comes for ``seconds`` (the probe's pace; not a synchronisation)."""
    executor.spin_until_future_complete(Future(), timeout_sec=seconds)


def wait_heard_by(executor, node, name: str, timeout: float = 60.0) -> bool:
    """Wait until node ``name`` (another process) answers a parameter request of ``node``:
    its participant has then matched the probe's subscriptions, made before the client."""
    client = AsyncParameterClient(node, name)
    deadline = time.monotonic() + timeout
    while not client.services_are_ready():
        if time.monotonic() > deadline:
            return False
        spin_for(executor, 0.05)
    future = client.get_parameters(["use_sim_time"])
    while not future.done():
        if time.monotonic() > deadline:
            return False
        spin_for(executor, 0.05)
    return True


def bag_figures(folder: Path) -> dict[str, dict]:
    """Per loop topic: recorded count, the writers' first and last sequence numbers seen,
    and how many writers (more than one: a stray process on the domain)."""
    from pam_arm_bag import BagReader

    out = {}
    with BagReader(folder) as reader:
        for topic in LOOP_TOPICS:
            if topic not in reader.topics:
                out[topic] = {"recorded": 0, "first": 1, "last": 0, "writers": 0}
                continue
            seqs = [m.sequence for m in reader.messages([topic], order="file")]
            out[topic] = {"recorded": reader.topics[topic].message_count,
                          "first": min(seqs, default=1), "last": max(seqs, default=0),
                          "writers": len(reader.topics[topic].offered_qos_profiles)}
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=10.0, help="length of the soak [min]")
    p.add_argument("--no-record", action="store_true", help="run without the recorder")
    p.add_argument("--rss-every", type=float, default=5.0, help="RSS sampling period [s]")
    p.add_argument("--warmup", type=float, default=None,
                   help="RSS growth is counted from this long into the run [s] "
                        "(default: 60 s, at most a fifth of the run)")
    p.add_argument("--keep", action="store_true", help="keep the bag and the logs")
    opts = p.parse_args()
    seconds = opts.minutes * 60.0
    warmup = opts.warmup if opts.warmup is not None else min(60.0, seconds / 5)
    record, why_not = (False, "--no-record") if opts.no_record else recorder_available()
    work = Path(tempfile.mkdtemp(prefix="pam-arm-soak-"))
    load0 = os.getloadavg()[0]
    bag = work / "bag"
    print(f"soak: {opts.minutes:g} min realtime, domain {DOMAIN} (this machine only), "
          f"{os.cpu_count()} cores; work folder {work}")
    print("recorder: " + ("on" if record else f"OFF ({why_not})"))

    context = rclpy.Context()
    rclpy.init(context=context)
    probe = rclpy.create_node("soak_probe", context=context)
    taps = {}
    for topic, type_name in LOOP_TOPICS.items():
        tap = taps[topic] = _Count()
        sub = probe.create_subscription(message_class(type_name), topic, tap, PROBE_QOS,
                                        raw=True)
        sub._callback_type = Subscription.CallbackType.WithMessageInfo  # see _Count
    asker = rclpy.create_node("soak_asker", context=context)  # made after the probe
    executor = EventsExecutor(context=context)
    executor.add_node(probe)
    executor.add_node(asker)

    params = {"pam_arm_sim": {"mode": "realtime", "duration": seconds},
              "pam_arm_controller": {"law": "sta"}}
    cmds = graph.commands(params, record=bag if record else None)
    names = (["recorder"] if record else []) + ["reference", "controller", "plant"]
    logs = {n: open(work / f"{n}.log", "w") for n in names}
    procs: dict[str, subprocess.Popen] = {}
    samples: list[tuple[float, dict]] = []
    cpu0: dict[str, float] = {}
    cpu_last: dict[str, tuple[float, float]] = {}  # process → (at [s], CPU seconds since start)
    code = 1
    try:
        for name, cmd in zip(names[:-1], cmds[:-1]):
            procs[name] = subprocess.Popen(cmd, stdout=logs[name], stderr=subprocess.STDOUT)
        # Every node that publishes a loop topic has matched the probe before the run starts.
        for node_name in ("pam_arm_reference", "pam_arm_controller"):
            if not wait_heard_by(executor, asker, node_name):
                print(f"error: {node_name} did not come up; see {work}")
                return 1
        procs["plant"] = subprocess.Popen(cmds[-1], stdout=logs["plant"],
                                          stderr=subprocess.STDOUT)
        while taps["/joint_states"].count == 0:
            if procs["plant"].poll() is not None:
                print(f"error: the plant ended before it ran; see {work / 'plant.log'}")
                return 1
            spin_for(executor, 0.05)
        start = time.monotonic()
        cpu0 = {n: cpu_seconds(pr.pid) or 0.0 for n, pr in procs.items()}
        next_sample, next_line = start, start + 60.0
        deadline = start + seconds * 1.5 + 120.0
        while procs["plant"].poll() is None and time.monotonic() < deadline:
            spin_for(executor, 0.05)
            now = time.monotonic()
            if now >= next_sample:
                samples.append((now - start, {n: rss_kb(pr.pid) for n, pr in procs.items()}))
                for n, pr in procs.items():  # the last CPU reading of each live process
                    c = cpu_seconds(pr.pid)
                    if c is not None:
                        cpu_last[n] = (now - start, c - cpu0[n])
                next_sample += opts.rss_every
            if now >= next_line:
                print(f"  {now - start:5.0f} s: {taps['/joint_states'].count} states received",
                      flush=True)
                next_line += 60.0
        wall = time.monotonic() - start
        code = procs["plant"].poll()
        if code is None:
            print("error: the plant did not finish in time")
            procs["plant"].send_signal(signal.SIGINT)
            code = procs["plant"].wait(timeout=30)
        # The last messages in flight to the probe (bounded: until a quiet half second).
        quiet_since, last = time.monotonic(), sum(t.count for t in taps.values())
        while time.monotonic() - quiet_since < 0.5 and time.monotonic() < deadline + 10:
            spin_for(executor, 0.05)
            total = sum(t.count for t in taps.values())
            if total != last:
                quiet_since, last = time.monotonic(), total
    finally:
        for pr in procs.values():
            if pr.poll() is None:
                pr.send_signal(signal.SIGINT)
        for pr in procs.values():
            try:
                pr.wait(timeout=60)
            except subprocess.TimeoutExpired:
                pr.kill()
                pr.wait()
        for f in logs.values():
            f.close()
        executor.shutdown()
        probe.destroy_node()
        asker.destroy_node()
        rclpy.try_shutdown(context=context)

    plant_log = (work / "plant.log").read_text()
    done = re.search(r"done: ([\d.]+) s of sim time in (\d+) steps; (\d+) states published "
                     r"> 1 ms late, (\d+) steps skipped", plant_log)
    if done is None:
        print(f"error: no 'done' line from the plant (exit code {code}); see {work}")
        return 1
    steps, late, skipped = int(done.group(2)), int(done.group(3)), int(done.group(4))
    safe = plant_log.count("safe state ΔP = 0")
    stamps = [(float(m.group(1)), m.group(2)) for m in
              re.finditer(r"\[(\d+\.\d+)\] \[pam_arm_sim\]: (.*)", plant_log)]
    began = next((t for t, text in stamps if "running" in text), None)
    safe_at = [t - began for t, text in stamps if "safe state" in text and began is not None]

    print(f"\nplant: {steps} steps in {wall:.1f} s of wall time ({steps / wall:.2f} Hz); "
          f"exit code {code}")
    print(f"late steps: {late} states published > 1 ms after their deadline "
          f"({late / steps:.3%}), {skipped} steps skipped after a stall, "
          f"{safe} safe-state entries"
          + (" (at " + ", ".join(f"{t:.1f}" for t in safe_at) + " s of wall time into the run)"
             if safe_at else ""))
    print(f"load average (1 min) at start {load0:.2f}, at end {os.getloadavg()[0]:.2f}: other "
          "work on this machine shares its cores with the graph")

    recorded = bag_figures(bag) if record else {}
    # Lost = what a receiver misses from its first message on (gaps, and the end); a receiver
    # whose subscription matched a writer only after its first messages "joined late": shown
    # apart, since that is start-up (discovery), not a loss of the running graph.
    print(f"\n{'':<19}{'':>10}{'--- probe ---':>24}" + (f"{'--- bag ---':>24}" if record else ""))
    print(f"{'topic':<19}{'published':>10}{'received':>10}{'late by':>8}{'lost':>6}"
          + (f"{'recorded':>10}{'late by':>8}{'lost':>6}" if record else ""))
    total_lost = 0
    for topic in LOOP_TOPICS:
        tap, rec = taps[topic], recorded.get(topic, {})
        # Published: the writer's sequence numbers (from 1) as far as any receiver saw them;
        # for the plant's topics also its own count of steps (one state and clock each).
        published = max(tap.last, rec.get("last", 0))
        if topic in ("/joint_states", "/clock"):
            published = max(published, steps)
        joined = (tap.first or 1) - 1
        lost_probe = published - joined - tap.count
        total_lost += lost_probe
        line = f"{topic:<19}{published:>10}{tap.count:>10}{joined:>8}{lost_probe:>6}"
        if record:
            joined_bag = max(rec.get("first", 1), 1) - 1
            lost_bag = published - joined_bag - rec["recorded"]
            total_lost += lost_bag
            line += f"{rec['recorded']:>10}{joined_bag:>8}{lost_bag:>6}"
            if rec.get("writers", 1) > 1:
                line += f"  ({rec['writers']} writers: a stray process on domain {DOMAIN}?)"
        print(line)
    print(f"messages lost, all topics and receivers: {total_lost}")
    answered = max(taps["/delta_p"].last, recorded.get("/delta_p", {}).get("last", 0))
    stale = (work / "controller.log").read_text().count("reference is stale")
    print(f"states the controller did not answer: {steps - answered} of {steps}; stale-reference "
          f"warnings: {stale}. (In realtime it answers every state it takes, at once; a state "
          f"it never took was dropped from its input queue, KEEP_LAST {LOOP_QOS.depth}, while "
          "its process was descheduled, or its answer was cut off as the run ended.)")

    print(f"\nRSS [MB] (sampled every {opts.rss_every:g} s; growth from {warmup:g} s into the "
          f"run to its end; target < {RSS_TARGET_MB:g} MB)")
    print(f"{'process':<12}{'at start':>10}{'at warm-up':>12}{'at end':>9}{'max':>8}"
          f"{'growth':>9}  CPU")
    for name in procs:
        series = [(t, s[name]) for t, s in samples if s.get(name)]
        if not series:
            print(f"{name:<12}  (no samples)")
            continue
        first = series[0][1] / 1024
        at_warm = next((v for t, v in series if t >= warmup), series[-1][1]) / 1024
        end = series[-1][1] / 1024
        peak = max(v for _, v in series) / 1024
        at, used = cpu_last.get(name, (0.0, 0.0))
        share = f"{100 * used / at:5.1f} % of a core" if at else "—"
        verdict = "ok" if end - at_warm < RSS_TARGET_MB else "OVER"
        print(f"{name:<12}{first:>10.1f}{at_warm:>12.1f}{end:>9.1f}{peak:>8.1f}"
              f"{end - at_warm:>+8.2f} {verdict}  {share}")
    if opts.keep:
        print(f"\nkept: {work}")
    else:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if code == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
