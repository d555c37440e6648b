"""The realtime graph as three processes next to bare rclpy nodes doing the same I/O.

Each loop node of pam-arm has a bare twin with the same topics in and out, the same types,
QoS and executor (EventsExecutor, raw subscriptions, pre-serialized messages), and nothing
else: no parameters, no sim time, no checks, no law.

* plant: a thread sleeping to each 1 ms deadline publishes ``/clock``, ``plant_state`` and
  ``joint_states``; ``delta_p`` is subscribed and its latest value held;
* reference: ``/clock`` in, ``reference`` out;
* controller: ``joint_states`` and ``reference`` in, ``delta_p`` and ``controller_state`` out,
  each state answered at once.

With a priority, the bare plant and the bare controller raise every thread of their process to
SCHED_FIFO as pam-arm's do, so that the ratios measure the nodes' code, not the priority.

A probe in the calling process subscribes ``joint_states``, ``delta_p`` and
``controller_state`` and takes the middleware's receive time of each: the share of states
received more than 1 ms after their deadline (the grid: the earliest arrival less its
stamp in the second that follows), and ΔP after state (the ``delta_p`` answering a state,
paired with it through the ``controller_state`` published with it, against the state's
arrival). CPU per step: each
process's utime + stime (``/proc/<pid>/stat``) over the middle of the run, per state.

    python benchmarks/sameio.py plant|reference|controller SECONDS PRIORITY   # a bare twin
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

_TICKS = os.sysconf("SC_CLK_TCK")
_WINDOW = 1000  # states (1 s) over which the probe finds the grid
ROLES = ("reference", "controller", "plant")


def cpu_seconds(pid: int) -> float | None:
    """utime + stime of a live process [s], None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return (int(fields[11]) + int(fields[12])) / _TICKS


def _fifo(tids, priority: int) -> None:
    for tid in tids:
        os.sched_setscheduler(tid, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                              os.sched_param(priority))


def bare(role: str, seconds: float, priority: int) -> None:
    """One bare twin, until SIGINT/SIGTERM (the plant: until its last step)."""
    import signal

    import rclpy
    from rclpy.experimental import EventsExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    from pam_arm_common import wire
    from pam_arm_common.names import JOINT, PLANT_STATE_FIELDS, STATE_FIELDS
    from pam_arm_common.ros.qos import LOOP_QOS
    from pam_arm_common.ros.realtime import process_threads, settle_garbage_collector

    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    rclpy.init()
    node = rclpy.create_node("bare_" + role)
    ex = EventsExecutor()
    ex.add_node(node)
    done = threading.Event()
    if role == "reference":
        clock_in, ref_out = wire.clock(), wire.reference(JOINT)
        pub = node.create_publisher(JointTrajectory, "reference", LOOP_QOS)

        def on_clock(data):
            sec, nanosec = clock_in.read(data)
            pub.publish(ref_out.write(sec, nanosec, 1.0, 0.0, 0.0))
        node.create_subscription(Clock, "/clock", on_clock, LOOP_QOS, raw=True)
    elif role == "controller":
        state_in, ref_in = wire.joint_state(JOINT), wire.reference(JOINT)
        dp_out, cs_out = wire.float64(), wire.float64_array(STATE_FIELDS)
        dp_pub = node.create_publisher(Float64, "delta_p", LOOP_QOS)
        cs_pub = node.create_publisher(Float64MultiArray, "controller_state", LOOP_QOS)
        latest = [(0, 0, 0.0, 0.0, 0.0)]

        def on_state(data):
            sec, nanosec, q, qdot, _ = state_in.read(data)
            dp_pub.publish(dp_out.write(q))
            cs_pub.publish(cs_out.write(sec + nanosec * 1e-9, *[0.0] * 12))
        node.create_subscription(JointState, "joint_states", on_state, LOOP_QOS, raw=True)
        node.create_subscription(JointTrajectory, "reference",
                                 lambda d: latest.__setitem__(0, ref_in.read(d)), LOOP_QOS,
                                 raw=True)
        if priority:
            _fifo(process_threads(), priority)
    else:
        clock_out, state_out = wire.clock(), wire.joint_state(JOINT)
        truth_out, dp_in = wire.float64_array(PLANT_STATE_FIELDS), wire.float64()
        clock_pub = node.create_publisher(Clock, "/clock", LOOP_QOS)
        truth_pub = node.create_publisher(Float64MultiArray, "plant_state", LOOP_QOS)
        state_pub = node.create_publisher(JointState, "joint_states", LOOP_QOS)
        held = [0.0]
        node.create_subscription(Float64, "delta_p",
                                 lambda d: held.__setitem__(0, dp_in.read(d)[0]), LOOP_QOS,
                                 raw=True)

        def pace():
            if priority:
                _fifo(process_threads(), priority)
            t0, steps = time.monotonic_ns(), int(seconds * 1000)
            for k in range(steps):
                remaining = t0 + k * 1_000_000 - time.monotonic_ns()
                if remaining > 0:
                    done.wait(remaining / 1e9)
                sec, nanosec = divmod(k * 1_000_000, 1_000_000_000)
                clock_pub.publish(clock_out.write(sec, nanosec))
                truth_pub.publish(truth_out.write(k * 1e-3, 0.0, 0.0, held[0], held[0], 0.0,
                                                  0.0, 0.0))
                state_pub.publish(state_out.write(sec, nanosec, 1.0, 0.0, 0.0))
            done.set()
        # Start once the controller is matched, as the plant does.
        while rclpy.ok() and not (state_pub.get_subscription_count() >= 2
                                  and node.count_publishers("delta_p")
                                  and clock_pub.get_subscription_count()):
            ex.spin_once(timeout_sec=0.05)
        for _ in range(100):
            ex.spin_once(timeout_sec=0.01)
        threading.Thread(target=pace, daemon=True).start()
    settle_garbage_collector()
    try:
        while rclpy.ok() and not done.is_set():
            ex.spin_once(timeout_sec=0.1)
    except BaseException:  # noqa: BLE001  (a signal at shutdown: just end)
        pass
    rclpy.try_shutdown()


class Probe:
    """Receive times of the states, the ΔPs and the controller's states (raw, with info)."""

    def __init__(self, context) -> None:
        import rclpy
        from rclpy.subscription import Subscription
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, Float64MultiArray

        from pam_arm_common import wire
        from pam_arm_common.names import JOINT, STATE_FIELDS
        from pam_arm_common.ros.qos import LOOP_QOS

        self.node = rclpy.create_node("sameio_probe", context=context)
        state_in, cs_in = wire.joint_state(JOINT), wire.float64_array(STATE_FIELDS)
        self.states: list[tuple[int, int]] = []  # (stamp ns, received ns)
        self.answers: dict[int, float] = {}  # controller_state sequence number → t of the state
        self.commands: dict[int, int] = {}  # delta_p sequence number → received ns

        def on_state(m):
            data, info = m
            sec, nanosec = state_in.read(data)[:2]
            self.states.append((sec * 1_000_000_000 + nanosec, info["received_timestamp"]))

        def on_answer(m):
            data, info = m
            self.answers[info["publication_sequence_number"]] = cs_in.read(data)[0]

        def on_command(m):
            self.commands[m[1]["publication_sequence_number"]] = m[1]["received_timestamp"]

        for cls, topic, cb in ((JointState, "joint_states", on_state),
                               (Float64MultiArray, "controller_state", on_answer),
                               (Float64, "delta_p", on_command)):
            sub = self.node.create_subscription(cls, topic, cb, LOOP_QOS, raw=True)
            sub._callback_type = Subscription.CallbackType.WithMessageInfo

    def figures(self) -> dict:
        stamps = np.array([s for s, _ in self.states], dtype=np.int64)
        received = np.array([r for _, r in self.states], dtype=np.int64)
        order = np.argsort(stamps)
        stamps, received = stamps[order], received[order]
        behind = received - stamps
        # The grid: the earliest arrival less its stamp over the next second, so that a plant
        # that skipped ahead after a stall (its grid moved) is measured against its new grid.
        ahead = np.concatenate([behind, np.full(_WINDOW - 1, behind.max())])
        grid = np.lib.stride_tricks.sliding_window_view(ahead, _WINDOW).min(axis=1)
        late = (behind - grid) / 1e6
        arrival = dict(zip(np.round(stamps / 1e6).astype(int), received))
        after = []
        for seq, t in self.answers.items():
            got, sent = self.commands.get(seq), arrival.get(round(t * 1e3))
            if got is not None and sent is not None:
                after.append((got - sent) / 1e6)
        after = np.array(after)
        return {"states": len(stamps), "late": float(np.mean(late > 1.0)),
                "answered": len(after),
                "after_p50": float(np.percentile(after, 50)) if len(after) else float("nan"),
                "after_p99": float(np.percentile(after, 99)) if len(after) else float("nan")}


def commands(kind: str, seconds: float, priority: int) -> list[list[str]]:
    """Command lines of the three loop processes (reference, controller, plant)."""
    if kind == "bare":
        return [[sys.executable, __file__, role, str(seconds), str(priority)] for role in ROLES]
    from pam_arm import graph

    # The plant starts once the probe is matched, as the bare plant does.
    return graph.commands({"pam_arm_sim": {"mode": "realtime", "duration": seconds,
                                           "realtime_priority": priority,
                                           "wait_for": ("sameio_probe",)},
                           "pam_arm_controller": {"law": "sta", "realtime_priority": priority}})


def run(kind: str, seconds: float, priority: int, logs: Path | None = None) -> dict:
    """One realtime run of ``kind`` (``bare`` or ``pam-arm``): the probe's figures and each
    process's CPU per step [ms] over the run's middle (from 2 s in to 1 s before its end)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future

    context = rclpy.Context()
    rclpy.init(context=context)
    probe = Probe(context)
    ex = EventsExecutor(context=context)
    ex.add_node(probe.node)
    procs = {}
    for role, cmd in zip(ROLES, commands(kind, seconds, priority)):
        out = open(logs / f"{kind}-{role}.log", "w") if logs else subprocess.DEVNULL
        procs[role] = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)
    try:
        def spin(until):
            while not until() and procs["plant"].poll() is None:
                ex.spin_until_future_complete(Future(), timeout_sec=0.02)

        spin(lambda: bool(probe.states))
        first = time.monotonic()
        spin(lambda: time.monotonic() > first + 2.0)
        cpu0 = {r: cpu_seconds(p.pid) for r, p in procs.items()}
        n0 = len(probe.states)
        spin(lambda: time.monotonic() > first + seconds - 1.0)
        cpu1 = {r: cpu_seconds(p.pid) for r, p in procs.items()}
        steps = len(probe.states) - n0
        spin(lambda: False)  # to the plant's end
        quiet = time.monotonic() + 0.5
        while time.monotonic() < quiet:
            ex.spin_until_future_complete(Future(), timeout_sec=0.05)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
        for p in procs.values():
            p.wait()
        ex.shutdown()
        probe.node.destroy_node()
        rclpy.try_shutdown(context=context)
    out = probe.figures()
    out["cpu"] = {r: 1e3 * (cpu1[r] - cpu0[r]) / max(steps, 1)
                  if cpu0[r] is not None and cpu1[r] is not None else float("nan")
                  for r in ROLES}
    return out


if __name__ == "__main__":
    bare(sys.argv[1], float(sys.argv[2]), int(sys.argv[3]))
