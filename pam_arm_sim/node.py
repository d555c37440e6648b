"""The plant node ``pam_arm_sim``: owns sim time, steps the arm, publishes its state.

Publishes ``/clock``, ``joint_states`` (joint ``elbow``: the measured q, q̇ and τ) and
``plant_state`` (the truth, labelled by ``PLANT_STATE_FIELDS``) for every step t_k and
subscribes ``delta_p``. Two modes (parameter ``mode``):

* ``realtime``: a thread of its own wakes at each step's wall-clock deadline on the dt grid
  (a late wake-up catches up, so it never drifts); the latest ΔP is held; no ΔP for
  ``command_timeout`` → safe state ΔP = 0.
* ``lockstep``: publish the state for t_k, advance when the ΔP answering it arrives. While it
  waits longer than ``command_timeout`` (wall time) it says for which peer and publishes the
  pending state again, so a restarted controller or reference picks the run up where it
  stopped. Each ΔP is a step, so only the controller's count: a ΔP is taken with the gid of
  its publisher, and one from a node that takes no states is refused (see
  :meth:`PlantNode._take_commands`).

Both start once a controller (a ``delta_p`` publisher and a ``joint_states`` subscriber), a
reference (a ``reference`` publisher) and the nodes named in ``wait_for`` (e.g. a recorder)
are on the graph, and every subscriber it shows is matched.
"""

from __future__ import annotations

import threading
import time

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from pam_arm_common import wire
from pam_arm_common.names import (CLOCK, DELTA_P, JOINT, JOINT_STATES, PLANT_NODE, PLANT_STATE,
                                  PLANT_STATE_FIELDS, REFERENCE)
from pam_arm_common.diagnostics import ERROR, OK, WARN, Diagnostics, Report
from pam_arm_common.ros import (LOOP_QOS, ConfigParameters, matched, node_key, process_threads,
                                realtime_priority, run, wall_timer)
from pam_arm_common.sender import SenderSubscription
from pam_arm_sim.plant import PLAUSIBLE_DELTA_P, Plant, PlantConfig, StateOutOfRange

__all__ = ["PlantNode", "main"]

_CATCH_UP = 100  # steps; a realtime tick later than this skips ahead instead of bursting
_STALL = 1.0  # s of wall time; a lockstep wait this long is a lost peer, not a slow one
_LATE_NS = 1_000_000  # a realtime state published this long after its wall deadline is late
#: s of wall time a lockstep ΔP waits for the graph to show its sender: discovery can lag a
#: message by a few ms, and the controller's first answer after a restart must not be lost.
_UNKNOWN_HOLD = 5.0
_REFRESH = 0.05  # s; while a ΔP waits for its sender, the graph is asked again at most this often
_NODE_UNKNOWN = "_NODE_NAME_UNKNOWN_"  # rmw's name for the node of an endpoint it knows alone


class PlantNode(Node):
    """The simulated arm as a ROS node (see the module docstring)."""

    def __init__(self, node_name: str = PLANT_NODE, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.params = ConfigParameters(self, PlantConfig, self._on_parameters)
        cfg = self.params.config
        self.plant = Plant.from_config(cfg)
        self._steps = cfg.steps  # of the run; 0 = run on
        self.finished = Future()  #: done after ``duration`` of sim time, or on a diverged state
        self.exit_code = 0  #: 1 once the state has left the physical range
        self.started = False
        self._ready_checks = 0
        self.skipped = 0  #: realtime steps skipped after a very late tick
        self.late = 0  #: realtime states published > 1 ms after their deadline t0 + k·dt
        #: The longest wall time between two state publications [ns], and the sim time [s] of
        #: the state that ended it: a stall of the plant shows here, one of a subscriber not.
        self.longest_gap_ns, self.longest_gap_at = 0, 0.0
        self._last_publish = 0
        self.safe = False  #: in the safe state (no ΔP for ``command_timeout``)
        self._last_command_k = 0  # step at which the last good ΔP arrived
        self._latest = 0.0  # realtime: the ΔP held until the next one arrives
        # The loop's messages go out and come in serialized (pam_arm_common.wire): same bytes,
        # a fraction of the cost at 1 kHz.
        self._state_wire, self._clock_wire = wire.joint_state(JOINT), wire.clock()
        self._command_wire = wire.float64()
        self._truth_wire = wire.float64_array(PLANT_STATE_FIELDS)
        self._state_pub = self.create_publisher(JointState, JOINT_STATES, LOOP_QOS)
        self._truth_pub = self.create_publisher(Float64MultiArray, PLANT_STATE, LOOP_QOS)
        self._clock_pub = self.create_publisher(Clock, CLOCK, LOOP_QOS)
        self._lockstep = cfg.mode == "lockstep"
        self._command_sub = self.create_subscription(Float64, DELTA_P, self._on_delta_p, LOOP_QOS,
                                                     raw=True)
        # Lockstep: the ΔP are taken from this one, with their senders; the executor's above
        # only rings the bell. Made after it: a message from another process was then always
        # there when the bell rang (made before, 1.7 % of the bells came first and the step
        # waited for the watch timer).
        self._senders = (SenderSubscription(self, Float64, DELTA_P, LOOP_QOS) if self._lockstep
                         else None)
        # gid → node of the controllers found. Only these are kept: a node seen taking no states
        # may be a controller whose subscription is not on the graph yet.
        self._controllers: dict[bytes, str] = {}
        self._held: list[tuple[float, bytes, bytes]] = []  # (since, ΔP, gid): sender not shown yet
        self._refreshed = 0.0  # monotonic s of the last look at the graph for senders
        self.intruders: dict[str, int] = {}  #: lockstep: node → its delta_p messages refused
        #: Lockstep: bells rung, ΔP taken, and bells whose ΔP had not reached the polled
        #: subscription yet (the watch timer takes it then).
        self.rung, self.taken, self.missed = 0, 0, 0
        self._waiting_since = time.monotonic()
        self._t0 = 0  # monotonic ns of step 0 (realtime)
        self._watch = wall_timer(self, min(cfg.command_timeout, 0.05), self._on_watch)
        self._pacer: threading.Thread | None = None  # realtime: steps at the wall deadlines
        self._lower = None  # puts the threads the pacer raised back (not all are the plant's)
        self._stop_pacing = threading.Event()
        # Held by the pacer over a step and by a parameter change over its application.
        self._stepping = threading.Lock()
        self._progress = (time.monotonic(), 0)  # wall time and step of the last progress line
        wall_timer(self, 2.0, self._on_progress)
        self._reported = (time.monotonic(), 0, 0, 0, 0)  # wall time, k, late, skipped, saturated
        self.saturated_steps = 0  #: steps whose command the limit clipped
        Diagnostics(self, "loop", self.report, stamp=lambda: self.plant.t_ns)
        self.get_logger().info(
            f"{cfg.mode}, dt = {cfg.dt:g} s, model {cfg.model} with {cfg.uncertainty:+.1%} on "
            f"every δ, q0 = {cfg.initial_position:g} rad; waiting for a controller and a reference")

    # -- parameters --------------------------------------------------------------------

    def _on_parameters(self, cfg: PlantConfig, names: set) -> None:
        plant = self.plant
        with self._stepping:  # realtime: never in the middle of the pacer's step
            if names & {"model", "uncertainty"}:
                plant.set_model(cfg.true_model())
            plant.limit = cfg.delta_p_limit
            plant.set_sensors(cfg.position_resolution, cfg.position_noise, cfg.velocity_noise)
            self._steps = cfg.steps
            if cfg.delay_steps != plant.delay_steps:
                plant.set_delay(cfg.delay_steps)

    # -- the loop ----------------------------------------------------------------------

    def _peers(self) -> list[str]:
        """What is missing for the loop to run, in words; empty when all is there."""
        # Graph queries take names as given, not remapped: ask with the resolved names.
        missing = []
        if self._state_pub.get_subscription_count() == 0:
            missing.append(f"a {self._state_pub.topic_name} subscriber (the controller)")
        if self.count_publishers(self._command_sub.topic_name) == 0:
            missing.append(f"a {self._command_sub.topic_name} publisher (the controller)")
        reference = self.resolve_topic_name(REFERENCE)
        if self.count_publishers(reference) == 0:
            missing.append(f"a {reference} publisher (the reference node)")
        for name in self.params.config.wait_for:
            node = node_key(self, name)
            # Either topic will do (a recorder of a few topics still takes /clock); the run
            # starts only with every subscriber shown matched anyway (_all_matched).
            if not any(matched(self, pub, needs=node) for pub in (self._state_pub, self._clock_pub)):
                missing.append(f"{node[0].rstrip('/')}/{node[1]} subscribed to "
                               f"{self._state_pub.topic_name} or {self._clock_pub.topic_name}")
        return missing

    def _all_matched(self) -> bool:
        # plant_state may have no reader (the loop needs none), but one it has sees t = 0.
        truth = self._truth_pub
        return (all(matched(self, pub) for pub in (self._state_pub, self._clock_pub))
                and (not self.get_subscriptions_info_by_topic(truth.topic_name)
                     or matched(self, truth)))

    def _publish_state(self) -> None:
        plant = self.plant
        now = time.monotonic_ns()
        if now - self._last_publish > self.longest_gap_ns and self._last_publish:
            self.longest_gap_ns = now - self._last_publish
            self.longest_gap_at = plant.t
        self._last_publish = now
        sec, nanosec = divmod(plant.t_ns, 1_000_000_000)
        self._clock_pub.publish(self._clock_wire.write(sec, nanosec))
        # The truth first: it is out before the controller can answer the measured state.
        p_bicep, p_tricep = plant.pressures()
        self._truth_pub.publish(self._truth_wire.write(
            plant.t, plant.q, plant.qdot, plant.commanded, plant.acting, p_bicep, p_tricep,
            1.0 if plant.saturated else 0.0))
        self._state_pub.publish(self._state_wire.write(sec, nanosec, plant.q_m, plant.qdot_m,
                                                       plant.torque))

    def _start(self) -> None:
        self.started = True
        cfg = self.params.config
        self.get_logger().info("controller and reference found: running"
                               + (f" for {cfg.duration:g} s of sim time" if cfg.duration else ""))
        if self._lockstep:
            self._waiting_since = time.monotonic()
            self._publish_state()
        else:
            self._t0 = time.monotonic_ns()
            self._publish_state()
            # Not an executor timer: it wakes a period after its last call, so it drifts and
            # then bursts to catch up; a thread sleeping to each deadline publishes on time.
            self._pacer = threading.Thread(target=self._pace, name="pam_arm_sim realtime",
                                           daemon=True)
            self._pacer.start()

    def _done(self) -> bool:
        steps = self._steps
        if steps and self.plant.k >= steps and not self.finished.done():
            late = (f"; {self.late} states published > 1 ms late, {self.skipped} steps skipped"
                    if not self._lockstep else "")
            late += (f"; longest gap between two states {self.longest_gap_ns / 1e6:.1f} ms "
                     f"(before t = {self.longest_gap_at:g} s)")
            self.get_logger().info(f"done: {self.plant.t:g} s of sim time in {self.plant.k} steps"
                                   + late)
            self.finished.set_result(self.plant.k)
        return self.finished.done()

    def _on_delta_p(self, data: bytes) -> None:
        if self._senders is None:
            self._on_command(data)
            return
        self.rung += 1
        self._take_commands()
        if self.taken < self.rung:
            self.missed += 1

    def _take_commands(self) -> None:
        """Lockstep: every ΔP waiting, by its sender. A node that takes the states (a
        controller) answers them; any other node's ΔP is refused and counted, or it would add a
        step. Whether a sender is not the controller is asked of the graph when its ΔP is there
        (at most every ``_REFRESH``; the ΔP waits till then), never taken from an older look. A
        ΔP whose sender the graph does not show yet waits for it for up to ``_UNKNOWN_HOLD``,
        and is looked at again on the next bell and on the watch timer."""
        now = time.monotonic()
        held, self._held = self._held, []
        waiting = {gid for _, _, gid in held}
        while (taken := self._senders.take()) is not None:
            held.append((now, *taken))
            self.taken += 1
        if not held:
            return
        undecided = {gid for _, _, gid in held} - self._controllers.keys()
        looked: dict[bytes, tuple[str, bool]] = {}
        if undecided and (undecided - waiting or now - self._refreshed >= _REFRESH):
            looked = self._delta_p_senders()
            self._refreshed = now
            self._controllers.update({g: node for g, (node, c) in looked.items() if c})
        for since, data, gid in held:
            if gid in self._controllers:
                self._on_command(data)
            elif gid in looked:
                self._refuse_sender(looked[gid][0], f"it takes no {self._state_pub.topic_name}: "
                                    "not the controller")
            elif now - since < _UNKNOWN_HOLD:
                self._held.append((since, data, gid))
            else:
                self._refuse_sender("a publisher the graph never showed",
                                    f"not on the graph for {_UNKNOWN_HOLD:g} s")
                self.get_logger().error(
                    "lockstep: a delta_p was refused whose publisher the graph has not shown "
                    f"for {_UNKNOWN_HOLD:g} s; if it was the controller's, the run now waits for "
                    "an answer that will not come: restart the controller",
                    throttle_duration_sec=5.0)

    def _refuse_sender(self, who: str, why: str) -> None:
        self.plant.rejected += 1
        n = self.intruders[who] = self.intruders.get(who, 0) + 1
        self.get_logger().warn(
            f"lockstep: delta_p from {who} refused ({why}); each delta_p is a step, only the "
            f"controller's count; {n} refused from it so far", throttle_duration_sec=1.0)

    def _on_command(self, data: bytes) -> None:
        fast = self._command_wire.read(data)
        value = fast[0] if fast is not None else deserialize_message(data, Float64).data
        plant = self.plant
        good = plant.accepts(value)
        if good:
            self._latest = value  # before the watchdog is fed: never a stale command after it
            self._last_command_k = plant.k
            if self.safe:
                self.safe = False
                self.get_logger().info("delta_p is back: leaving the safe state")
        else:
            plant.rejected += 1
            self.get_logger().warn(
                f"delta_p = {value!r} refused (not finite, or |ΔP| > {PLAUSIBLE_DELTA_P:g} kPa): "
                f"holding {plant.last_good:g} kPa; {plant.rejected} refused so far",
                throttle_duration_sec=1.0)
        if not self._lockstep:
            return
        if self.started and not self.finished.done():
            # The answer for the pending state, even when refused: the step goes on with the
            # last good ΔP held, as it would in realtime.
            if not self._step(value if good else plant.last_good):
                return
            self._waiting_since = time.monotonic()
            if not self._done():
                self._publish_state()

    def report(self) -> Report:
        """The loop's health over the last report period, for ``/diagnostics``."""
        now, k = time.monotonic(), self.plant.k
        then, k0, late0, skipped0, saturated0 = self._reported
        self._reported = (now, k, self.late, self.skipped, self.saturated_steps)
        steps = k - k0
        late, skipped = self.late - late0, self.skipped - skipped0
        r = Report(values={"mode": self.params.config.mode, "sim time [s]": f"{self.plant.t:.3f}",
                           "steps/s": f"{steps / max(now - then, 1e-9):.0f}",
                           "late > 1 ms": late, "skipped": skipped, "safe state": self.safe,
                           "saturated steps": self.saturated_steps - saturated0,
                           "refused delta_p": self.plant.rejected,
                           "refused delta_p senders": len(self.intruders),
                           "bells before their delta_p": self.missed,
                           "longest gap [ms]": f"{self.longest_gap_ns / 1e6:.1f}"})
        if self.exit_code:
            r.worse(ERROR, "stopped: the state left the physical range")
        elif self.finished.done():
            r.message = "done"
        elif self.safe:
            r.worse(ERROR, "safe state: no delta_p for command_timeout")
        elif not self.started:
            r.worse(WARN, "waiting for " + (", ".join(self._peers()) or "the graph to match"))
        elif self._lockstep and steps == 0:
            r.worse(WARN, f"lockstep: waiting for the delta_p answering t = {self.plant.t:g} s")
        elif steps == 0:
            r.worse(ERROR, "realtime: no step made in the last period")
        elif skipped:
            r.worse(WARN, f"{skipped} steps skipped")
        elif steps and late > 0.01 * steps:
            r.worse(WARN, f"{100 * late / steps:.1f} % of states late > 1 ms")
        if self.intruders:
            r.worse(WARN, f"delta_p refused from {', '.join(sorted(self.intruders))}")
        if self.saturated_steps > saturated0 and r.level == OK:
            r.message = "saturated"
        return r

    def _step(self, delta_p: float) -> bool:
        """One step of the plant; False when the state left the physical range, which ends the
        run with an error (a model integrated past it would only produce overflow)."""
        try:
            self.plant.step(delta_p)
            self.saturated_steps += self.plant.saturated
        except StateOutOfRange as exc:
            self.get_logger().error(f"{exc}: stopping the run")
            self.exit_code = 1
            if not self.finished.done():
                self.finished.set_result(self.plant.k)
            return False
        return True

    def _pace(self) -> None:
        self._lower = realtime_priority(self, self.params.config.realtime_priority,
                                        "realtime pacer (every thread)", process_threads())
        dt_ns = self.plant.dt_ns
        while not (self._stop_pacing.is_set() or self.finished.done()):
            remaining = self._t0 + (self.plant.k + 1) * dt_ns - time.monotonic_ns()
            if remaining > 0 and self._stop_pacing.wait(remaining / 1e9):
                return
            try:
                with self._stepping:
                    self._on_tick()
            except Exception as exc:  # noqa: BLE001  (a dead pacer would stop the arm unsaid)
                self.get_logger().error(f"realtime stepping failed: {exc!r}; stopping the run")
                self.exit_code = 1
                if not self.finished.done():
                    self.finished.set_result(self.plant.k)
                return

    def destroy_node(self) -> None:
        self._stop_pacing.set()
        if self._pacer is not None and self._pacer is not threading.current_thread():
            self._pacer.join()
        if self._lower is not None:
            self._lower()
        if self._senders is not None:
            self._senders.destroy()
        super().destroy_node()

    def _on_tick(self) -> None:
        plant = self.plant
        cfg = self.params.config
        now = time.monotonic_ns()
        due = (now - self._t0) // plant.dt_ns
        behind = due - plant.k
        if behind > _CATCH_UP:
            # Far too late (the machine stalled): skip ahead rather than race through the
            # backlog; the skipped steps are counted, the grid is kept.
            self.skipped += behind - 1
            self._t0 += (behind - 1) * plant.dt_ns
            self.get_logger().warn(f"realtime: {behind} steps late, skipped {behind - 1}",
                                   throttle_duration_sec=1.0)
            behind = 1
        timeout_steps = cfg.command_timeout / cfg.dt
        for _ in range(behind):
            if plant.k - self._last_command_k > timeout_steps:
                if not self.safe:
                    self.safe = True
                    plant.hold_safe()
                    self._latest = 0.0  # the command from before the timeout is not reused
                    self.get_logger().warn(f"no delta_p for {cfg.command_timeout:g} s: safe state "
                                           "ΔP = 0 until commands return")
                if not self._step(0.0):
                    return
            elif not self._step(self._latest):
                return
            if self._done():
                return
            if now - self._t0 - plant.k * plant.dt_ns > _LATE_NS:
                self.late += 1
            self._publish_state()

    def _delta_p_senders(self) -> dict[bytes, tuple[str, bool]]:
        """The ``delta_p`` publishers the graph shows: gid → (node, whether the node takes the
        states, i.e. is a controller). Left out, so that their ΔP wait: one whose node the
        graph does not know yet, and one not among the states' readers while the graph does
        not show every reader by its node (a controller's subscription may show after its
        publisher; a ΔP of its refused would be lost, and the run would wait for ever)."""
        def key(info):
            return f"{info.node_namespace.rstrip('/')}/{info.node_name}"

        infos = self.get_subscriptions_info_by_topic(self._state_pub.topic_name)
        readers = {key(i) for i in infos if i.node_name != _NODE_UNKNOWN}
        every_reader = (all(i.node_name != _NODE_UNKNOWN for i in infos)
                        and len(infos) >= self._state_pub.get_subscription_count())
        senders = {}
        for i in self.get_publishers_info_by_topic(self._command_sub.topic_name):
            controller = key(i) in readers
            if i.node_name != _NODE_UNKNOWN and (controller or every_reader):
                senders[bytes(i.endpoint_gid)] = (key(i), controller)
        return senders

    def _intruders(self) -> list[str]:
        """Lockstep: nodes that publish ``delta_p`` without taking the states, so not a
        controller: named (even before they send anything), their ΔP refused one by one by
        :meth:`_take_commands`, which asks the graph itself."""
        senders = self._delta_p_senders()
        return sorted({node for node, controller in senders.values() if not controller})

    def _on_progress(self) -> None:
        if self._lockstep and not self.finished.done():
            intruders = self._intruders()
            if intruders:
                self.get_logger().warn(
                    f"lockstep: {', '.join(intruders)} publish(es) on "
                    f"{self._command_sub.topic_name} but take(s) no states: not the controller, "
                    "so its messages are refused",
                    throttle_duration_sec=10.0)
        if not self.started or self.finished.done():
            return
        now, k = time.monotonic(), self.plant.k
        rate = (k - self._progress[1]) / (now - self._progress[0])
        self._progress = (now, k)
        cfg = self.params.config
        total = f" of {cfg.duration:g}" if cfg.duration else ""
        extra = f", {self.skipped} skipped" if self.skipped else ""
        extra += f", {self.late} late > 1 ms" if self.late else ""
        extra += ", SAFE STATE" if self.safe else ""
        if self.longest_gap_ns > 10 * self.plant.dt_ns:
            extra += (f", longest gap between states {self.longest_gap_ns / 1e6:.0f} ms "
                      f"(before t = {self.longest_gap_at:.3f} s)")
        self.get_logger().info(f"t = {self.plant.t:.1f}{total} s, {rate:.0f} steps/s "
                               f"({rate * cfg.dt:.1f}x real time){extra}")

    def _on_watch(self) -> None:
        if self.finished.done():
            return
        if self._senders is not None:
            self._take_commands()  # a bell that rang before its ΔP came, a sender now shown
        if not self.started:
            # Start once the peers are there and every subscriber the graph shows (a recorder
            # too) is matched, and that has held for a few checks: who joins at the same
            # moment then sees the run from t = 0.
            missing = self._peers()
            ready = not missing and self._all_matched()
            self._ready_checks = self._ready_checks + 1 if ready else 0
            if missing and time.monotonic() - self._waiting_since > _STALL:
                self.get_logger().info(f"waiting for {', '.join(missing)}",
                                       throttle_duration_sec=5.0)
            if self._ready_checks >= 4:
                self._start()
                self._progress = (time.monotonic(), 0)
            return
        if not self._lockstep:
            return
        waited = time.monotonic() - self._waiting_since
        if waited < max(self.params.config.command_timeout, _STALL):
            return
        missing = self._peers()
        self.get_logger().warn(
            f"lockstep: waiting {waited:.1f} s for the delta_p answering t = {self.plant.t:g} s"
            + (f"; missing {', '.join(missing)}" if missing else "; peers are there, sending "
               "the state again"), throttle_duration_sec=2.0)
        # A peer that (re)joined missed the state it must answer: send it again. A live
        # controller answers each stamp once, so the repeat cannot give a second answer.
        self._publish_state()
        self._waiting_since = time.monotonic()


def main(args: list[str] | None = None) -> int:
    """Console script ``pam-arm-sim``."""
    return run(lambda context: [PlantNode(context=context)], args)


if __name__ == "__main__":
    raise SystemExit(main())
