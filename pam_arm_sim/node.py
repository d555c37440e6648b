"""The plant node ``pam_arm_sim``: owns sim time, steps the arm, publishes its state.

Publishes ``/clock``, ``joint_states`` (joint ``elbow``: the measured q, q̇ and τ) and
``plant_state`` (the truth) for every step t_k and subscribes ``delta_p``. Two modes:

* ``realtime``: a thread of its own wakes at each step's wall-clock deadline on the dt grid
  (a late wake-up catches up, so it never drifts); the latest ΔP is held; no ΔP for
  ``command_timeout`` → safe state ΔP = 0.
* ``lockstep``: publish the state for t_k, advance when the ΔP answering it arrives. While it
  waits longer than ``command_timeout`` (wall time) it says for which peer and publishes the
  pending state again, so a restarted controller or reference picks the run up where it
  stopped.

In both, only the controller's ΔP drive the arm: each is taken with the gid of its publisher,
and one from a node that takes no states is named and refused (:mod:`pam_arm_sim.sender_gate`).

Both start once a controller (a ``delta_p`` publisher and a ``joint_states`` subscriber), a
reference (a ``reference`` publisher) and the nodes named in ``wait_for`` (e.g. a recorder)
are on the graph, and every subscriber it shows is matched. The rules are pure modules wired
here: the sender gate, :mod:`~pam_arm_sim.pacer`, :mod:`~pam_arm_sim.loop_statistics`.
"""

from __future__ import annotations

import threading
import time

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.task import Future

from pam_arm_common import wire
from pam_arm_common.diagnostics import Report
from pam_arm_common.names import (
    CLOCK,
    DELTA_P,
    JOINT,
    JOINT_STATES,
    LOCKSTEP,
    PLANT_NODE,
    PLANT_STATE,
    PLANT_STATE_FIELDS,
    REFERENCE,
)
from pam_arm_common.ros.clocks import wall_timer
from pam_arm_common.ros.diagnostics import Diagnostics
from pam_arm_common.ros.graph import matched, node_key
from pam_arm_common.ros.messages import topic_class
from pam_arm_common.ros.parameters import ConfigParameters
from pam_arm_common.ros.process import run
from pam_arm_common.ros.qos import LOOP_QOS
from pam_arm_common.ros.realtime import process_threads, realtime_priority
from pam_arm_common.ros.sender import SenderSubscription
from pam_arm_common.usage import answer_help
from pam_arm_sim.loop_statistics import LoopStatistics, LoopStatus
from pam_arm_sim.pacer import Pacer
from pam_arm_sim.plant import PLAUSIBLE_DELTA_P, Plant, PlantConfig, StateOutOfRange
from pam_arm_sim.sender_gate import Decision, SenderGate, Verdict, graph_senders

__all__ = ["PlantNode", "main"]

_STALL = 1.0  # s of wall time; a lockstep wait this long is a lost peer, not a slow one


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
        self.started, self._ready_checks = False, 0
        self.stats = LoopStatistics()  #: gaps, saturated steps, and the loop's reports
        self.stats.begin(time.monotonic())
        self.pacer = Pacer(self.plant.dt_ns)  #: realtime: the deadlines, late and skipped steps
        self.safe = False  #: in the safe state (no ΔP for ``command_timeout``)
        self._last_command_k = 0  # step at which the last good ΔP arrived
        self._latest = 0.0  # realtime: the ΔP held until the next one arrives
        # The loop's messages go out and come in serialized: same bytes, a fraction of the cost.
        self._state_wire, self._clock_wire = wire.joint_state(JOINT), wire.clock()
        self._command_wire = wire.float64()
        self._truth_wire = wire.float64_array(PLANT_STATE_FIELDS)
        self._state_pub = self.create_publisher(topic_class(JOINT_STATES), JOINT_STATES, LOOP_QOS)
        self._truth_pub = self.create_publisher(topic_class(PLANT_STATE), PLANT_STATE, LOOP_QOS)
        self._clock_pub = self.create_publisher(topic_class(CLOCK), CLOCK, LOOP_QOS)
        self._lockstep = cfg.mode == LOCKSTEP
        command = topic_class(DELTA_P)
        self._command_sub = self.create_subscription(command, DELTA_P, self._on_delta_p, LOOP_QOS,
                                                     raw=True)
        # The ΔP are taken from this one, with their senders; the executor's above only wakes
        # the plant up. Made after it, a message from another process is there at
        # the wake-up (made before, 1.7 % of the wake-ups came first and waited for the watch).
        self._senders = SenderSubscription(self, command, DELTA_P, LOOP_QOS)
        #: Whose ΔP drive the arm, and the counts of those refused.
        self.gate = SenderGate(self._state_pub.topic_name)
        self._waiting_since = time.monotonic()
        self._watch = wall_timer(self, min(cfg.command_timeout, 0.05), self._on_watch)
        self._pacing: threading.Thread | None = None  # realtime: steps at the wall deadlines
        self._lower = None  # puts the threads the pacer raised back (not all are the plant's)
        self._stop_pacing = threading.Event()
        # Held by the pacer over a step and by a parameter change over its application.
        self._stepping = threading.Lock()
        wall_timer(self, 2.0, self._on_progress)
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
            publishers = (self._state_pub, self._clock_pub)
            if not any(matched(self, pub, needs=node) for pub in publishers):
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
        self.stats.published(time.monotonic_ns(), plant.t)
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
        self._waiting_since = time.monotonic()  # the wait for the first answer
        self._publish_state()  # realtime too: its clock starts at the answer (_start_pacing)

    def _start_pacing(self) -> None:
        """Realtime: step 0 is at the controller's first ΔP (not before: no safe state at start)."""
        self.pacer.start(time.monotonic_ns())
        self.get_logger().info("realtime: the controller's delta_p is flowing: the clock starts")
        # Not an executor timer: it wakes a period after its last call, so it drifts and then
        # bursts to catch up; a thread sleeping to each deadline publishes on time.
        self._pacing = threading.Thread(target=self._pace, name="pam_arm_sim realtime",
                                        daemon=True)
        self._pacing.start()

    def _status(self) -> LoopStatus:
        return LoopStatus(self.params.config.mode, self.plant.k, self.plant.t, self.pacer.late,
                          self.pacer.skipped, self.safe, self.plant.rejected,
                          tuple(self.gate.refused), self.gate.early_wakeups, self.started,
                          self.finished.done(), bool(self.exit_code))

    def _done(self) -> bool:
        steps = self._steps
        if steps and self.plant.k >= steps and not self.finished.done():
            self.get_logger().info(self.stats.done(self._status()))
            self.finished.set_result(self.plant.k)
        return self.finished.done()

    def _on_delta_p(self, data: bytes) -> None:
        self._take_commands(wakeup=True)

    def _take_commands(self, wakeup: bool = False) -> None:
        """Every ΔP waiting, decided by its sender (:class:`SenderGate`): the controller's are
        taken, any other node's are refused and counted, those whose sender the graph does not
        show yet wait. ``wakeup``: the executor's subscription woke us.
        """
        arrivals = iter(self._senders.take, None)
        for decision in self.gate.decide(time.monotonic(), arrivals, self._delta_p_senders,
                                         wakeup):
            if decision.verdict is Verdict.ACCEPT:
                self._on_command(decision.data)
            elif decision.verdict is Verdict.REFUSE:
                self._refuse_sender(decision)

    def _refuse_sender(self, refused: Decision) -> None:
        self.plant.rejected += 1
        self.get_logger().warn(
            f"{self.params.config.mode}: delta_p from {refused.sender} refused ({refused.reason});"
            f" only the controller's drive the arm; {refused.refused_so_far} refused from it "
            "so far", throttle_duration_sec=1.0)
        if refused.never_shown:
            self.get_logger().error(
                "a delta_p was refused whose publisher the graph has not shown "
                f"for {self.gate.hold:g} s; if it was the controller's, the run now waits for "
                "an answer that will not come: restart the controller",
                throttle_duration_sec=5.0)

    def _on_command(self, data: bytes) -> None:
        fast = self._command_wire.read(data)
        value = (fast[0] if fast is not None
                 else deserialize_message(data, topic_class(DELTA_P)).data)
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
            if good and self.started and self._pacing is None:
                self._start_pacing()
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
        return self.stats.report(time.monotonic(), self._status(), self._peers)

    def _step(self, delta_p: float) -> bool:
        """One step of the plant; False when the state left the physical range, which ends the
        run with an error (a model integrated past it would only produce overflow).
        """
        try:
            self.plant.step(delta_p)
            self.stats.saturated_steps += self.plant.saturated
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
        while not (self._stop_pacing.is_set() or self.finished.done()):
            remaining = self.pacer.wait_ns(self.plant.k, time.monotonic_ns())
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
        if self._pacing is not None and self._pacing is not threading.current_thread():
            self._pacing.join()
        if self._lower is not None:
            self._lower()
        self._senders.destroy()
        super().destroy_node()

    def _on_tick(self) -> None:
        plant = self.plant
        cfg = self.params.config
        now = time.monotonic_ns()
        steps, skipped = self.pacer.due(plant.k, now)
        if skipped:  # far too late (the machine stalled): skipped ahead, the grid kept
            self.get_logger().warn(f"realtime: {skipped + 1} steps late, skipped {skipped}",
                                   throttle_duration_sec=1.0)
        timeout_steps = cfg.command_timeout / cfg.dt
        for _ in range(steps):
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
            self.pacer.published(plant.k, now)
            self._publish_state()

    def _delta_p_senders(self) -> dict[bytes, tuple[str, bool]]:
        """The ``delta_p`` publishers the graph shows: gid → (node, takes the states?)."""
        return graph_senders(self.get_subscriptions_info_by_topic(self._state_pub.topic_name),
                             self._state_pub.get_subscription_count(),
                             self.get_publishers_info_by_topic(self._command_sub.topic_name))

    def _not_controllers(self) -> list[str]:
        """Nodes on ``delta_p`` taking no states (their ΔP are refused)."""
        senders = self._delta_p_senders()
        return sorted({node for node, controller in senders.values() if not controller})

    def _on_progress(self) -> None:
        if not self.finished.done():
            others = self._not_controllers()
            if others:
                self.get_logger().warn(
                    f"{', '.join(others)} publish(es) on "
                    f"{self._command_sub.topic_name} but take(s) no states: not the controller, "
                    "so its messages are refused",
                    throttle_duration_sec=10.0)
        if not self.started or self.finished.done():
            return
        cfg = self.params.config
        self.get_logger().info(self.stats.progress(time.monotonic(), self._status(), cfg.dt,
                                                   self.plant.dt_ns, cfg.duration))

    def _on_watch(self) -> None:
        if self.finished.done():
            return
        self._take_commands()  # a wake-up that came before its ΔP, a sender now shown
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
                self.stats.running(time.monotonic())
            return
        if not self._lockstep and self._pacing is not None:
            return  # realtime and running: the pacer and the command timeout see to it
        waited = time.monotonic() - self._waiting_since
        if waited < max(self.params.config.command_timeout, _STALL):
            return
        missing = self._peers()
        self.get_logger().warn(
            f"{self.params.config.mode}: waiting {waited:.1f} s for the delta_p answering t = "
            f"{self.plant.t:g} s" + (f"; missing {', '.join(missing)}" if missing else
                                     "; peers are there, sending the state again"),
            throttle_duration_sec=2.0)
        # A peer that (re)joined missed the state it must answer: send it again. A live
        # controller answers each stamp once, so the repeat cannot give a second answer.
        self._publish_state()
        self._waiting_since = time.monotonic()


def main(args: list[str] | None = None) -> int:
    """Console script ``pam-arm-sim``."""
    if answer_help("pam-arm-sim", __doc__, PlantConfig, args):
        return 0
    return run(lambda context: [PlantNode(context=context)], args)


if __name__ == "__main__":
    raise SystemExit(main())
