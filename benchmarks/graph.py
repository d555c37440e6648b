"""Speed of the node graph, next to bare rclpy measured in the same run (the floor).

Lockstep: steps per second of the whole graph (plant, reference, controller) in one process
(EventsExecutor and SingleThreadedExecutor) and as three processes; the floor is the same
three-node ring with std_msgs/Float64 on every edge and no work in the callbacks: plant →
(clock) reference → controller → plant, plus plant → controller.

Realtime, one process: achieved rate, share of steps published more than 1 ms after their
wall-clock deadline, and loop latency from a state's publication to the arrival of the answer
for it (p50/p99/max).

Realtime, three processes (``sameio.py``): each loop node next to a bare rclpy node with the
same topics in and out, types, QoS and executor, run alternately: CPU per step of each
process, the share of states a probe receives more than 1 ms after their deadline, and ΔP
after its state (p50/p99) at the probe, each as a ratio to the bare run before it.

    python benchmarks/graph.py [--lockstep-seconds 10] [--realtime-seconds 20] [--repeats 2]
                               [--priorities 50] [--only-realtime]

Prints figures; asserts nothing. Runs on a domain of its own, on this machine only.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from contextlib import contextmanager

import numpy as np

from pam_arm_common.isolation import claim_domain

DOMAIN = claim_domain()

import rclpy  # noqa: E402  (after the domain is claimed)
import sameio  # noqa: E402  (benchmarks/, beside this script)
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.task import Future  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray  # noqa: E402

from pam_arm import graph  # noqa: E402
from pam_arm_common.ros.qos import LOOP_QOS  # noqa: E402
from pam_arm_common.ros.realtime import settle_garbage_collector  # noqa: E402
from pam_arm_sim.node import PlantNode  # noqa: E402

# -- the bare floor ----------------------------------------------------------------------

BARE = r'''
import sys, rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from std_msgs.msg import Float64
from pam_arm_common.ros.qos import LOOP_QOS
role = sys.argv[1]
rclpy.init()
node = Node("bare_" + role)
if role == "reference":
    pub = node.create_publisher(Float64, "bare_r", LOOP_QOS)
    node.create_subscription(Float64, "bare_clock", lambda m: pub.publish(m), LOOP_QOS)
else:
    pub = node.create_publisher(Float64, "bare_u", LOOP_QOS)
    held = {}
    def answer(key, m):
        held[key] = m.data
        if len(held) == 2 and held["x"] == held["r"]:
            pub.publish(m); held.clear()
    node.create_subscription(Float64, "bare_x", lambda m: answer("x", m), LOOP_QOS)
    node.create_subscription(Float64, "bare_r", lambda m: answer("r", m), LOOP_QOS)
ex = EventsExecutor(); ex.add_node(node)
try:
    while rclpy.ok():
        ex.spin_once(timeout_sec=0.1)
except BaseException:
    pass
'''


class BarePlant(Node):
    """The plant end of the bare ring: publishes clock and state k, waits for the answer."""

    def __init__(self, steps: int, **kw):
        super().__init__("bare_plant", **kw)
        self.steps, self.k = steps, 0
        self.clock = self.create_publisher(Float64, "bare_clock", LOOP_QOS)
        self.state = self.create_publisher(Float64, "bare_x", LOOP_QOS)
        self.create_subscription(Float64, "bare_u", self.on_answer, LOOP_QOS)
        self.done = Future()
        self.t0 = None

    def ready(self) -> bool:
        return (self.state.get_subscription_count() > 0 and self.clock.get_subscription_count() > 0
                and self.count_publishers("bare_u") > 0 and self.count_publishers("bare_r") > 0)

    def kick(self):
        self.t0 = time.perf_counter()
        self.publish()

    def publish(self):
        m = Float64(data=float(self.k))
        self.clock.publish(m)
        self.state.publish(m)

    def on_answer(self, m):
        self.k += 1
        if self.k >= self.steps:
            self.elapsed = time.perf_counter() - self.t0
            self.done.set_result(True)
        else:
            self.publish()


def bare_in_process(steps: int) -> float:
    """Steps/s of the bare ring with its three nodes in one process (EventsExecutor)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = EventsExecutor(context=ctx)
    plant = BarePlant(steps, context=ctx)
    ref = Node("bare_reference", context=ctx)
    rpub = ref.create_publisher(Float64, "bare_r", LOOP_QOS)
    ref.create_subscription(Float64, "bare_clock", lambda m: rpub.publish(m), LOOP_QOS)
    ctl = Node("bare_controller", context=ctx)
    upub = ctl.create_publisher(Float64, "bare_u", LOOP_QOS)
    held = {}

    def answer(key, m):
        held[key] = m.data
        if len(held) == 2 and held["x"] == held["r"]:
            upub.publish(m)
            held.clear()

    ctl.create_subscription(Float64, "bare_x", lambda m: answer("x", m), LOOP_QOS)
    ctl.create_subscription(Float64, "bare_r", lambda m: answer("r", m), LOOP_QOS)
    for n in (plant, ref, ctl):
        ex.add_node(n)
    return _run_bare(ex, plant, ctx, [plant, ref, ctl])


@contextmanager
def _bare_peers():
    """(context, executor) in this process, with the bare reference and controller running
    in processes of their own until the block ends."""
    procs = [subprocess.Popen([sys.executable, "-c", BARE, role])
             for role in ("reference", "controller")]
    try:
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        yield ctx, EventsExecutor(context=ctx)
    finally:
        for p in procs:
            p.terminate()
            p.wait()


def bare_processes(steps: int) -> float:
    """Steps/s of the bare ring with reference and controller in processes of their own."""
    with _bare_peers() as (ctx, ex):
        plant = BarePlant(steps, context=ctx)
        ex.add_node(plant)
        return _run_bare(ex, plant, ctx, [plant])


def _run_bare(ex, plant, ctx, nodes) -> float:
    deadline = time.monotonic() + 30
    while not plant.ready() and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    for _ in range(20):  # let the matching settle, as the real plant does
        ex.spin_once(timeout_sec=0.01)
    plant.kick()
    while not plant.done.done():
        ex.spin_until_future_complete(plant.done, timeout_sec=1.0)
    rate = plant.steps / plant.elapsed
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return rate


# -- the graph ---------------------------------------------------------------------------

def lockstep_in_process(seconds: float, executor_cls) -> float:
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    params = {"pam_arm_sim": {"mode": "lockstep", "duration": seconds},
              "pam_arm_controller": {"law": "sta"}}
    nodes = graph.build(ctx, params)
    ex = executor_cls(context=ctx)
    for n in nodes:
        ex.add_node(n)
    plant = nodes[-1]
    while not plant.started:
        ex.spin_once(timeout_sec=0.05)
    t0, k0 = time.perf_counter(), plant.plant.k
    while not plant.finished.done():
        ex.spin_until_future_complete(plant.finished, timeout_sec=1.0)
    rate = (plant.plant.k - k0) / (time.perf_counter() - t0)
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return rate


class TimedPlant(PlantNode):
    """The plant node, noting when each state goes out and when its answer comes back."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.sent: dict[int, int] = {}
        self.latency: list[int] = []
        self.lateness: list[int] = []
        self.create_subscription(Float64MultiArray, "controller_state", self._on_answer, LOOP_QOS)

    def _publish_state(self):
        now = time.monotonic_ns()
        super()._publish_state()
        self.sent[self.plant.k] = now
        if not self._lockstep:
            self.lateness.append(now - (self.pacer.t0_ns + self.plant.k * self.plant.dt_ns))

    def _on_answer(self, msg):
        # controller_state is published right after delta_p: its arrival is the answer's.
        k = round(msg.data[0] / self.plant.dt)
        sent = self.sent.pop(k, None)
        if sent is not None:
            self.latency.append(time.monotonic_ns() - sent)


def realtime(seconds: float) -> dict:
    """One realtime run of the whole graph in this process."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    plant_params = {"mode": "realtime", "duration": seconds}
    plant = TimedPlant(context=ctx, parameter_overrides=[Parameter(k, value=v)
                                                         for k, v in plant_params.items()])
    ex = EventsExecutor(context=ctx)
    ex.add_node(plant)
    others = graph.build(ctx, {"pam_arm_controller": {"law": "sta"}})[:-1]
    for n in others:
        ex.add_node(n)
    settle_garbage_collector()  # as pam_arm_common.ros.process.run does
    while not plant.started:
        ex.spin_once(timeout_sec=0.05)
    t0 = time.monotonic()
    while not plant.finished.done():
        ex.spin_until_future_complete(plant.finished, timeout_sec=1.0)
    wall = time.monotonic() - t0
    lat = np.array(plant.latency) / 1e6
    late = np.array(plant.lateness) / 1e6
    out = {"rate": plant.plant.k / wall,
           "late": float(np.mean(late > 1.0)) if len(late) else float("nan"),
           "skipped": plant.pacer.skipped, "answered": len(lat),
           "p50": np.percentile(lat, 50), "p99": np.percentile(lat, 99), "max": lat.max()}
    for n in [plant, *others]:
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return out


def lockstep_processes(seconds: float) -> float:
    cmds = graph.commands({"pam_arm_sim": {"mode": "lockstep", "duration": seconds},
                           "pam_arm_controller": {"law": "sta"}})
    procs = [subprocess.Popen(c, stderr=subprocess.DEVNULL) for c in cmds[:-1]]
    # The plant in this process, to time the run from its first step to its last.
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    plant = PlantNode(context=ctx, parameter_overrides=[Parameter("mode", value="lockstep"),
                                                        Parameter("duration", value=seconds)])
    ex = EventsExecutor(context=ctx)
    ex.add_node(plant)
    try:
        while not plant.started:
            ex.spin_once(timeout_sec=0.05)
        t0 = time.perf_counter()
        while not plant.finished.done():
            ex.spin_until_future_complete(plant.finished, timeout_sec=1.0)
        return plant.plant.k / (time.perf_counter() - t0)
    finally:
        plant.destroy_node()
        rclpy.try_shutdown(context=ctx)
        for p in procs:
            p.terminate()
            p.wait()


def _within(target: str, bare: float, ours: float) -> bool | None:
    """Whether one pair meets ``target`` ("<= 1.3x": a ratio to bare; "<= 1 ms": pam-arm's own
    figure); None for a figure with no target."""
    if not target:
        return None
    bound = float(target.split()[1].rstrip("x"))
    return (ours / bare if target.endswith("x") else ours) <= bound


def same_io(seconds: float, repeats: int, priorities: list[int]) -> None:
    """The three-process rows: bare and pam-arm alternately, each pair printed as ratios, then
    per figure the median ratio over the pairs and how many pairs met the target (one pair is
    noise: the machine is shared)."""
    print(f"realtime, three processes, 1 kHz, {seconds:g} s a run, bare then pam-arm, "
          f"{repeats} pair(s) per priority (load average {os.getloadavg()[0]:.2f} at start)")
    print(f"  {'priority':>8} {'figure':<26} {'bare':>9} {'pam-arm':>9} {'ratio':>7}   target")
    pairs: dict[tuple[int, str, str], list[tuple[float, float]]] = {}
    for _ in range(repeats):
        for priority in priorities:
            bare = sameio.run("bare", seconds, priority)
            ours = sameio.run("pam-arm", seconds, priority)
            rows = [(f"CPU per step {role} [ms]", bare["cpu"][role], ours["cpu"][role], "<= 1.3x")
                    for role in sameio.ROLES]
            rows += [("late > 1 ms at the probe", bare["late"], ours["late"], "<= 1.5x"),
                     ("ΔP after state p50 [ms]", bare["after_p50"], ours["after_p50"], ""),
                     ("ΔP after state p99 [ms]", bare["after_p99"], ours["after_p99"], "<= 1 ms")]
            for name, b, o, target in rows:
                ratio = o / b if b else float("nan")
                print(f"  {priority:>8} {name:<26} {b:>9.4f} {o:>9.4f} {ratio:>6.2f}x   {target}")
                pairs.setdefault((priority, name, target), []).append((b, o))
            print(f"  {'':>8} states / answered         {bare['states']:>9} {ours['states']:>9}"
                  f"   ({bare['answered']} / {ours['answered']} answered)")
    print(f"\n  {'priority':>8} {'over the pairs':<30} {'median ratio':>12}   pairs within target")
    for (priority, name, target), values in pairs.items():
        ratios = [o / b if b else float("nan") for b, o in values]
        met = [_within(target, b, o) for b, o in values]
        within = f"{sum(met)} of {len(met)} ({target})" if target else ""
        print(f"  {priority:>8} {name:<30} {np.median(ratios):>11.2f}x   {within}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lockstep-seconds", type=float, default=10.0,
                    help="sim time per lockstep run")
    ap.add_argument("--realtime-seconds", type=float, default=20.0,
                    help="length of each realtime run")
    ap.add_argument("--repeats", type=int, default=2, help="bare/pam-arm pairs per priority")
    ap.add_argument("--priorities", type=int, nargs="+", default=[50],
                    help="realtime_priority values to alternate (0 = normal priority)")
    ap.add_argument("--only-realtime", action="store_true", help="skip the lockstep rows")
    args = ap.parse_args()
    steps = int(args.lockstep_seconds * 1000)
    import logging
    logging.disable(logging.INFO)

    print(f"domain {DOMAIN}; lockstep runs of {args.lockstep_seconds:g} s sim time, "
          f"realtime runs of {args.realtime_seconds:g} s; {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f}\n")
    if not args.only_realtime:
        print("lockstep, steps/s (x real time)            pam-arm     bare ring   target")
        one_bare = bare_in_process(steps)
        one_ev = lockstep_in_process(args.lockstep_seconds, EventsExecutor)
        one_st = lockstep_in_process(args.lockstep_seconds, SingleThreadedExecutor)
        three_bare = bare_processes(steps)
        three = lockstep_processes(args.lockstep_seconds)
        print(f"  one process, EventsExecutor           {one_ev:8.0f}    "
              f"{one_bare:8.0f}     >= 10000")
        print(f"  one process, SingleThreadedExecutor   {one_st:8.0f}")
        print(f"  three processes, EventsExecutor       {three:8.0f}    "
              f"{three_bare:8.0f}     >= 3000")
        print()
        print("realtime, 1 kHz, one process    rate [Hz]  late>1ms  skipped   "
              "latency p50 / p99 / max [ms]")
        r = realtime(args.realtime_seconds)
        print(f"  {'the graph':16s}            {r['rate']:8.2f}   {r['late']:7.2%}  "
              f"{r['skipped']:6d}    "
              f"{r['p50']:.3f} / {r['p99']:.3f} / {r['max']:.3f}   (target p99 <= 0.5; "
              "rate within 0.1 %, late <= 0.5 %)")
        print()
    same_io(args.realtime_seconds, args.repeats, args.priorities)


if __name__ == "__main__":
    main()
