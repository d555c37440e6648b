"""What the Foxglove bridge costs a running graph, measured in the same run without it.

Three realtime runs of the same 1 kHz graph (plant, reference, controller in one process,
STA) with a 100 Hz ``bench_stamp`` topic (std_msgs/Float64 holding the wall time of its
publication):

- floor: no bridge; a bare rclpy subscriber process measures publication → receipt latency;
- bridge: ``pam-arm-bridge`` as a process, no client;
- bridge + client: a Foxglove WebSocket client process (websockets) subscribed to every
  channel the bridge advertises, measuring publication → receipt of ``bench_stamp``.

Printed: the share of steps published more than 1 ms late (and its ratio to the floor's),
the bridge process's CPU [% of one core] (and its ratio to the graph process's), the
latency p50/p99 [ms] (and their ratio to the bare subscriber's).

With ``--forward N``: the forward rate with nothing decimated (``max_rate:=0``), in N
realtime runs of the same graph, each with two servers at once on the loop's topics: the
bridge and a bare foxglove-sdk relay (a raw subscription per topic whose callback logs the
bytes to a channel, nothing else), each with a client subscribed to those topics. Which of
the two starts first alternates from run to run. Printed per run and as the median: the
messages a second each client got per topic and each server's CPU, and the bridge's over the
relay's.

    python benchmarks/bridge.py [--seconds 20] [--forward N]

Prints figures; asserts nothing. Runs on a domain of its own, on this machine only.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time

import numpy as np

from pam_arm_common.isolation import claim_domain

DOMAIN = claim_domain()

import rclpy  # noqa: E402  (after the domain is claimed)
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from pam_arm import graph  # noqa: E402
from pam_arm_common.ros.clocks import wall_timer  # noqa: E402
from pam_arm_common.ros.realtime import settle_garbage_collector  # noqa: E402

STAMP_TOPIC = "bench_stamp"

BARE = r'''
import json, sys, time, rclpy
from rclpy.node import Node
from std_msgs.msg import Float64
rclpy.init()
node = Node("bench_bare_subscriber")
lat = []
node.create_subscription(Float64, "bench_stamp", lambda m: lat.append(time.time() - m.data), 10)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
print(json.dumps(lat))
'''

CLIENT = r'''
import json, struct, sys, time
from websockets.sync.client import connect
port, seconds = int(sys.argv[1]), float(sys.argv[2])
only = set(json.loads(sys.argv[3])) if len(sys.argv) > 3 else None
lat, counts, channels, subs = [], {}, {}, {}
with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            m = ws.recv(timeout=0.5)
        except TimeoutError:
            continue
        if isinstance(m, str):
            d = json.loads(m)
            if d["op"] == "status" and "nknown channel" in d["message"]:
                # foxglove-sdk 0.30 can refuse a subscription sent right after the
                # advertisement: ask again
                cid = int(d["message"].rsplit(":", 1)[1])
                again = [s for s, t in subs.items() if t == channels.get(cid)]
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": s, "channelId": cid} for s in again]}))
            if d["op"] == "advertise":
                new = [c for c in d["channels"] if c["id"] not in channels
                       and (only is None or c["topic"] in only)]
                for c in new:
                    channels[c["id"]] = c["topic"]
                    subs[len(subs) + 1] = c["topic"]
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": s, "channelId": i} for s, (i, t) in
                    zip(range(len(subs) - len(new) + 1, len(subs) + 1),
                        [(c["id"], c["topic"]) for c in new])]}))
        elif m[0] == 1:
            sub = struct.unpack_from("<I", m, 1)[0]
            topic = subs.get(sub)
            counts[topic] = counts.get(topic, 0) + 1
            if topic == "/bench_stamp":
                lat.append(time.time() - struct.unpack_from("<d", m, 13 + 4)[0])
print(json.dumps({"latency": lat, "counts": counts}))
'''


#: The loop's topics, which the bridge and the bare relay both serve in --forward.
LOOP_TOPICS = ["/joint_states", "/clock", "/reference", "/delta_p", "/controller_state",
               "/plant_state"]

RELAY = r'''
import json, sys, time, foxglove, rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from pam_arm_common.ros.messages import message_class
from pam_arm_common.msgdefs import message_definition
port, topics = int(sys.argv[1]), json.loads(sys.argv[2])
rclpy.init()
node = Node("bench_bare_relay")
fox = foxglove.Context()
server = foxglove.start_server(port=port, supported_encodings=["cdr"], context=fox)
qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
types, subs = {}, []
while len(types) < len(topics):
    types.update({t: ty[0] for t, ty in node.get_topic_names_and_types() if t in topics})
    time.sleep(0.1)
for topic, type_name in types.items():
    encoding, text = message_definition(type_name)
    channel = foxglove.Channel(topic, schema=foxglove.Schema(
        name=type_name, encoding=encoding, data=text.encode()), message_encoding="cdr",
        context=fox)
    subs.append(node.create_subscription(message_class(type_name), topic,
                                         lambda m, c=channel: c.log(m), qos, raw=True))
print("ready", flush=True)
executor = EventsExecutor()
executor.add_node(node)
try:
    while True:
        executor.spin_once(timeout_sec=0.1)
except KeyboardInterrupt:
    pass
'''


class Stamper(Node):
    def __init__(self, **kw):
        super().__init__("bench_stamper", **kw)
        pub = self.create_publisher(Float64, STAMP_TOPIC, 10)
        self.timer = wall_timer(self, 0.01, lambda: pub.publish(Float64(data=time.time())))


def _cpu(pid: int) -> float:
    """User + system CPU seconds of a process so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return
        except OSError:
            time.sleep(0.1)
    raise RuntimeError("the bridge never listened")


def run(seconds: float, bridge: bool, client: bool) -> dict:
    port = _free_port()
    side = []
    if bridge:
        side.append(subprocess.Popen([sys.executable, "-m", "pam_arm_live.bridge", "--ros-args",
                                      "-p", f"port:={port}", "-p",
                                      f'topic_rates:=["/{STAMP_TOPIC}=0"]', "--log-level",
                                      "warn"]))
        _wait_listening(port)
        time.sleep(3)  # discovery (up to 4.5 s on LOCALHOST): the bridge finds the topics
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = graph.build(ctx, {"pam_arm_sim": {"mode": "realtime", "duration": seconds},
                              "pam_arm_controller": {"law": "sta"}})
    nodes.append(Stamper(context=ctx))
    plant = nodes[-2]
    ex = EventsExecutor(context=ctx)
    for n in nodes:
        ex.add_node(n)
    watcher = None
    if client:
        watcher = subprocess.Popen([sys.executable, "-c", CLIENT, str(port), str(seconds + 2)],
                                   stdout=subprocess.PIPE, text=True)
    elif not bridge:
        watcher = subprocess.Popen([sys.executable, "-c", BARE, str(seconds + 2)],
                                   stdout=subprocess.PIPE, text=True)
    settle_garbage_collector()
    try:
        while not plant.started:
            ex.spin_once(timeout_sec=0.05)
        cpu0 = _cpu(side[0].pid) if side else 0.0
        own0, t0 = _cpu(os.getpid()), time.monotonic()
        while not plant.finished.done():
            ex.spin_until_future_complete(plant.finished, timeout_sec=1.0)
        wall = time.monotonic() - t0
        out = {"late": plant.pacer.late / max(plant.plant.k, 1), "skipped": plant.pacer.skipped,
               "graph_cpu": (_cpu(os.getpid()) - own0) / wall,
               "bridge_cpu": (_cpu(side[0].pid) - cpu0) / wall if side else float("nan")}
        if watcher is not None:
            result = json.loads(watcher.communicate(timeout=60)[0])
            lat = np.array(result["latency"] if client else result) * 1e3
            out["p50"], out["p99"] = (np.percentile(lat, 50), np.percentile(lat, 99)) \
                if len(lat) else (float("nan"), float("nan"))
            out["counts"] = result.get("counts", {}) if client else {}
    finally:
        for p in side:
            p.terminate()
            p.wait()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return out


def _servers(port: int, relay_port: int, relay_first: bool) -> list[subprocess.Popen]:
    """The bridge (every message) and the bare relay, started in the order asked."""
    bridge = [sys.executable, "-m", "pam_arm_live.bridge", "--ros-args", "-p", f"port:={port}",
              "-p", "max_rate:=0.0", "--log-level", "warn"]
    relay = [sys.executable, "-c", RELAY, str(relay_port), json.dumps(LOOP_TOPICS)]
    started = []
    for cmd in ([relay, bridge] if relay_first else [bridge, relay]):
        started.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL))
    return started


def forward_run(seconds: float, relay_first: bool) -> dict:
    """One realtime run served by the bridge and the bare relay at once: messages a second
    each client got, per topic."""
    port, relay_port = _free_port(), _free_port()
    side = []
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = graph.build(ctx, {"pam_arm_sim": {"mode": "realtime", "duration": seconds + 6},
                              "pam_arm_controller": {"law": "sta"}})
    plant = nodes[-1]
    ex = EventsExecutor(context=ctx)
    for n in nodes:
        ex.add_node(n)
    try:
        side = _servers(port, relay_port, relay_first)
        _wait_listening(port)
        _wait_listening(relay_port)
        while not plant.started:
            ex.spin_once(timeout_sec=0.05)
        # Both see the topics (the relay listens only once it has them all), then count.
        end = time.monotonic() + 3
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        names = ["relay", "bridge"] if relay_first else ["bridge", "relay"]
        cpu0, t0 = [_cpu(p.pid) for p in side], time.monotonic()
        clients = {name: subprocess.Popen([sys.executable, "-c", CLIENT, str(p), str(seconds),
                                           json.dumps(LOOP_TOPICS)], stdout=subprocess.PIPE,
                                          text=True)
                   for name, p in (("bridge", port), ("relay", relay_port))}
        while any(c.poll() is None for c in clients.values()):
            ex.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - t0
        got = {name: {t: n / seconds for t, n in json.loads(c.communicate()[0])["counts"].items()}
               for name, c in clients.items()}
        for name, p, c0 in zip(names, side, cpu0):
            got[name]["cpu"] = (_cpu(p.pid) - c0) / wall
        return got
    finally:
        for p in side:
            p.send_signal(2)
        for p in side:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def forward(runs: int, seconds: float) -> None:
    print(f"domain {DOMAIN}; forward rate, max_rate:=0, {runs} realtime runs of {seconds:g} s "
          f"at 1 kHz, bridge and bare relay at once [messages/s the client got]\n")
    ratios: dict[str, list[float]] = {}
    for i in range(runs):
        got = forward_run(seconds, relay_first=bool(i % 2))
        line = []
        for topic in LOOP_TOPICS:
            b, r = got["bridge"].get(topic, 0.0), got["relay"].get(topic, 0.0)
            ratios.setdefault(topic, []).append(b / r if r else float("nan"))
            line.append(f"{topic} {b:.0f}/{r:.0f}")
        cpu = got["bridge"]["cpu"], got["relay"]["cpu"]
        ratios.setdefault("CPU", []).append(cpu[0] / cpu[1])
        print(f"  run {i + 1} ({'relay' if i % 2 else 'bridge'} first): " + ", ".join(line)
              + f"; CPU {cpu[0]:.0%}/{cpu[1]:.0%} of a core")
    print("\n  bridge / relay, median over the runs: " + ", ".join(
        f"{t} {np.nanmedian(v):.2f}x" for t, v in ratios.items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="length of each realtime run")
    ap.add_argument("--forward", type=int, default=0, metavar="N",
                    help="instead: N runs of the bridge beside a bare relay, nothing decimated")
    args = ap.parse_args()
    import logging
    logging.disable(logging.INFO)
    if args.forward:
        return forward(args.forward, args.seconds)
    print(f"domain {DOMAIN}; realtime runs of {args.seconds:g} s at 1 kHz\n")
    floor = run(args.seconds, bridge=False, client=False)
    idle = run(args.seconds, bridge=True, client=False)
    busy = run(args.seconds, bridge=True, client=True)
    print("                      late>1ms (x floor)   bridge CPU (x graph's)   "
          "latency p50 / p99 [ms] (x floor)")
    print(f"  no bridge (floor)   {floor['late']:7.2%}              -                        "
          f"{floor['p50']:.3f} / {floor['p99']:.3f} (bare rclpy subscriber)")
    for label, r in (("bridge, no client", idle), ("bridge + client", busy)):
        ratio = r["late"] / floor["late"] if floor["late"] else float("nan")
        line = (f"  {label:18s}  {r['late']:7.2%} ({ratio:4.1f}x)     {r['bridge_cpu']:6.1%} "
                f"({r['bridge_cpu'] / r['graph_cpu']:.2f}x)")
        if "p50" in r:
            line += (f"          {r['p50']:.3f} / {r['p99']:.3f} "
                     f"({r['p50'] / floor['p50']:.1f}x / {r['p99'] / floor['p99']:.1f}x)")
        print(line)
    counts = busy.get("counts", {})
    print("\nmessages the client got per topic in the run:",
          ", ".join(f"{t} {n}" for t, n in sorted(counts.items(), key=lambda x: str(x[0]))))


if __name__ == "__main__":
    main()
