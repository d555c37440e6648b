"""The controller node ``pam_arm_controller``: ΔP for every state of the arm.

Subscribes ``joint_states`` and ``reference``, publishes ``delta_p`` (std_msgs/Float64, kPa)
and ``controller_state`` (std_msgs/Float64MultiArray, labelled layout, see
``pam_arm_common.names.STATE_FIELDS``) once per state answered.

The controller follows the time mode of the plant that sends the states (the plant's ``mode``
parameter, asked over its parameter service when its states first come): the user sets the
mode in one place.

* lockstep: a state is answered only with the reference stamped for it, exactly once per
  stamp; the run is then the same floats as the offline simulator. This is also how states
  are answered until the plant's mode is known. (A replay tells the mode of the run it
  replays; a sender with no ``mode`` parameter, such as a rig's own driver, is taken as
  realtime.)
* realtime: a state is answered at once with the newest reference not newer than it (usually
  one step old, since the reference takes one more hop); a reference older than
  ``reference_timeout`` is still used, with a warning that it is stale.

``law`` (csmc/sta/asta), every gain, ``delta_p_limit`` and ``velocity_source`` change while
running; a law switch is bumpless. Input that cannot be trusted (wrong joint, NaN, empty
arrays, stamps going backwards, a reference with no points) is ignored with a throttled
reason and counted in ``controller_state``.

A managed node (``pam_arm_control.lifecycle``), active from the start unless ``autostart`` is
false. Only while active does it answer (neither ΔP nor ``controller_state`` otherwise), but
it takes states and references all the time, so that activation answers the state a lockstep
plant waits on, with the law built on configure and started clean, as after a restart.
"""

from __future__ import annotations

import math
import time

from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.serialization import deserialize_message

from pam_arm_common import wire
from pam_arm_common.diagnostics import WARN, Report
from pam_arm_common.names import (
    CONTROLLER_NODE,
    CONTROLLER_STATE,
    DELTA_P,
    JOINT,
    JOINT_STATES,
    REALTIME,
    REFERENCE,
    STATE_FIELDS,
)
from pam_arm_common.ros.clocks import SimClock, wall_timer
from pam_arm_common.ros.diagnostics import Diagnostics
from pam_arm_common.ros.messages import topic_class
from pam_arm_common.ros.parameters import ConfigParameters, use_sim_time_by_default
from pam_arm_common.ros.process import run
from pam_arm_common.ros.qos import LOOP_QOS
from pam_arm_common.ros.realtime import process_threads, realtime_priority
from pam_arm_common.simtime import seconds
from pam_arm_common.usage import answer_help
from pam_arm_control.controller import SlidingModeController, gain_conditions, make_controller
from pam_arm_control.inbox import Answer, Inbox
from pam_arm_control.inputs import Refused, reference_values, state_values
from pam_arm_control.law import AdaptiveSuperTwisting, ControllerConfig, SuperTwisting
from pam_arm_control.lifecycle import ManagedNode
from pam_arm_control.plant_mode import PlantMode
from pam_arm_sim.model import preset

__all__ = ["ControllerNode", "main"]


class ControllerNode(ManagedNode):
    """The sliding-mode controller as a ROS node (see the module docstring)."""

    def __init__(self, node_name: str = CONTROLLER_NODE, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        use_sim_time_by_default(self)
        self.params = ConfigParameters(self, ControllerConfig, self._on_parameters)
        self.controller: SlidingModeController | None = None  #: built on configure
        self.rejected = 0  #: input messages refused so far
        self.last_refusal = ""  #: why the last one was refused, in words
        self.answered = 0  #: states answered so far
        self._refused_said: dict[str, float] = {}  # kind of refusal → when last said (wall)
        self._stale_since = None  # stamp [ns] of the first state answered with a stale reference
        # Lockstep answers every state, in order, once its reference is there (a replayed bag
        # streams them in); realtime only the newest.
        self._inbox = Inbox()
        self._last_dp = 0.0  # the last ΔP published [kPa]
        # A new run is told by the plant's clock going back, not by any one message's stamp:
        # anyone can publish on joint_states. On wall time the clock never goes back, so there
        # a state at t = 0 starts a new run.
        self._clock_went_back = False
        self._on_clock_jump = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                          on_clock_change=False), post_callback=self._clock_back)
        self._waiting_since = self._pending_since = time.monotonic()
        # The loop's messages come in and go out serialized (pam_arm_common.wire): the same
        # bytes, a fraction of the cost; messages of another layout take the ordinary path.
        self._joint_wire, self._reference_wire = wire.joint_state(JOINT), wire.reference(JOINT)
        self._command_wire, self._state_wire = wire.float64(), wire.float64_array(STATE_FIELDS)
        self._command_pub = self.create_publisher(topic_class(DELTA_P), DELTA_P, LOOP_QOS)
        self._state_pub = self.create_publisher(topic_class(CONTROLLER_STATE), CONTROLLER_STATE,
                                                LOOP_QOS)
        self._state_sub = self.create_subscription(topic_class(JOINT_STATES), JOINT_STATES,
                                                   self._on_joint_state_data, LOOP_QOS, raw=True)
        self._reference_sub = self.create_subscription(topic_class(REFERENCE), REFERENCE,
                                                       self._on_reference_data, LOOP_QOS, raw=True)
        wall_timer(self, 0.5, self._on_watch)
        self._plant_mode = PlantMode(self, self._state_sub.topic_name, self._follow)
        self._lower = None  # puts the receive path's priority back (set once realtime is known)
        wall_timer(self, 0.01, lambda: self._inbox.pending and self._try_answer())
        self.reference_age = math.nan  #: [s] of the reference used for the last answer
        self._reported = (0, 0)  # answered, rejected at the last report
        Diagnostics(self, "control", self.report)
        # Its clock is read only to check a stamp (pam_arm_control.inbox): /clock is taken when
        # asked, not at 1 kHz through a callback that would cost as much as the reference's.
        # Made last, since the node does not know this subscription to destroy it.
        self._sim_clock = SimClock(self, polled=True)
        try:
            self.start(self.params.config.autostart)
        except BaseException:
            self._sim_clock.destroy()
            raise

    # -- the lifecycle (pam_arm_control.lifecycle) ----------------------------------------

    def configure(self) -> None:
        cfg = self.params.config
        self.controller = make_controller(cfg, preset(cfg.model))
        self.get_logger().info(f"law {cfg.law}, λ = {cfg.surface_slope:g}, nominal model "
                               f"{cfg.model}; the time mode is the plant's")
        self._check_eq30()

    def activate(self) -> None:
        # A clean start, as after a restart: the law's state cleared, and the first answer
        # taken as the first of a run (no step before it: dt = 0).
        self.controller.reset()
        self._inbox.restart()
        if self._inbox.pending:
            self._try_answer()  # the state a lockstep plant waits on

    def cleanup(self) -> None:
        self.controller = None

    def report(self) -> Report:
        """The law in force, eq. 30, refused inputs and the reference's age, for /diagnostics."""
        self._sim_clock.now()  # the clock the report is stamped with, as of now
        cfg, state = self.params.config, self.lifecycle_state
        law = self.controller.law if self.controller is not None else None
        answered0, rejected0 = self._reported
        self._reported = (self.answered, self.rejected)
        r = Report(values={"lifecycle": state, "law": law.name if law else cfg.law,
                           "mode": self.mode or "asking the plant",
                           "answered": self.answered, "refused inputs": self.rejected,
                           "reference age [s]": f"{self.reference_age:.4f}"})
        if not self.active:
            until = "the node is restarted" if state == "finalized" else "it is activated"
            r.worse(WARN, f"{state}: no delta_p is published until {until} (a lockstep "
                    "plant waits, a realtime one goes safe)")
        if isinstance(law, SuperTwisting):
            eq30 = gain_conditions(self.controller, cfg)
            r.values["eq. 30"] = "holds" if eq30.satisfied else "fails"
            if not eq30.satisfied:
                r.worse(WARN, "eq. 30's sufficient conditions fail (convergence not guaranteed)")
        if isinstance(law, AdaptiveSuperTwisting):
            r.values["ASTA gain α"] = f"{float(law.gain):.4f}"
        if self.reference_age > cfg.reference_timeout:
            r.worse(WARN, f"the reference is stale: {self.reference_age:.3f} s old")
        if self.rejected > rejected0:
            r.worse(WARN, f"{self.rejected - rejected0} inputs refused in the last second")
        if (self.answered == answered0 and self.mode != REALTIME and self._inbox.pending
                and self.active):
            r.worse(WARN, "lockstep: a state waits for its reference")
        return r

    # -- parameters --------------------------------------------------------------------

    def _check_eq30(self) -> None:
        if self.controller is None:
            return
        conditions, law = gain_conditions(self.controller, self.params.config), self.controller.law
        if conditions is not None:
            # Two call sites: rclpy's logger refuses one call site logging at two severities
            # (it raised out of the parameter callback once the gains came to meet eq. 30).
            if conditions.satisfied:
                self.get_logger().info(conditions.explain(law))
            else:
                self.get_logger().warn(conditions.explain(law))

    def _on_parameters(self, cfg: ControllerConfig, names: set) -> None:
        if self.controller is None:
            return  # unconfigured: configure builds the law from the parameters then in force
        old = self.controller.law.name
        if self.controller.configure(cfg, names):
            self.get_logger().info(f"law {old} → {cfg.law} from the next state (bumpless)")
            self._check_eq30()
        elif any(n.startswith(("sta.", "asta.", "differentiator.")) or n == "velocity_source"
                 for n in names):
            self._check_eq30()

    # -- input -------------------------------------------------------------------------

    def _refuse(self, kind: str, what: str) -> None:
        """Count a refused input and say why, at most once a second for each ``kind`` of
        fault, so that a flood of one kind hides no other.
        """
        self.rejected += 1
        self.last_refusal = what
        now = time.monotonic()
        if now - self._refused_said.get(kind, -math.inf) >= 1.0:
            self._refused_said[kind] = now
            self.get_logger().warn(f"ignored {what}; {self.rejected} refused so far")

    def _on_joint_state_data(self, data: bytes) -> None:
        fast = self._joint_wire.read(data)  # (sec, nanosec, q, q̇, τ) of our one-joint layout
        if fast is None:  # another layout: decoded, checked
            got = state_values(deserialize_message(data, topic_class(JOINT_STATES)))
            return self._refuse(*got) if isinstance(got, Refused) else self._take_state(*got)
        self._take_state(fast[0] * 1_000_000_000 + fast[1], fast[2], fast[3])

    def _on_reference_data(self, data: bytes) -> None:
        fast = self._reference_wire.read(data)  # (sec, nanosec, q_d, q̇_d, q̈_d)
        if fast is None:
            got = reference_values(deserialize_message(data, topic_class(REFERENCE)))
            return self._refuse(*got) if isinstance(got, Refused) else self._take_reference(*got)
        self._take_reference(fast[0] * 1_000_000_000 + fast[1], fast[2:])

    def _take_state(self, t_ns: int, q: float, qdot: float) -> None:
        if not (math.isfinite(q) and math.isfinite(qdot)):
            return self._refuse("state value", f"joint_states with q = {q!r}, q̇ = {qdot!r}")
        taken = self._inbox.take_state(t_ns, q, qdot, self.mode != REALTIME,
                                       self._sim_clock.now, self._starts_new_run)
        for r in taken.refused:
            self._refuse(*r)
        if not taken.waiting:
            return
        if taken.new_run:
            self.get_logger().info(f"a new run from t = {seconds(t_ns):g} s (the plant's clock "
                                   "went back): controller reset")
            # The new run's plant may run in another mode: until it has said, answer in lockstep.
            self._plant_mode.forget()
            if self.controller is not None:
                self.controller.reset()
        self._clock_went_back = False
        if taken.alone:
            self._pending_since = time.monotonic()
        self._try_answer()

    def _starts_new_run(self, t_ns: int) -> bool:
        """Whether a state not newer than the newest starts a new run: the plant's clock went
        back (on wall time, which never goes back: a state at t = 0).
        """
        self._sim_clock.now()  # the plant's clock, if it went back, says so now
        on_wall_time = not self.get_parameter("use_sim_time").value
        return self._clock_went_back or (on_wall_time and t_ns == 0)

    def _take_reference(self, t_ns: int, values: tuple) -> None:
        if not all(math.isfinite(v) for v in values):
            return self._refuse("reference value", f"reference with non-finite values {values}")
        self._inbox.take_reference(t_ns, values)
        if self._inbox.pending:
            self._try_answer()

    # -- the answer --------------------------------------------------------------------

    def _try_answer(self) -> None:
        if not self.active:
            return  # held: activation answers it
        lockstep, plant = self.mode != REALTIME, self._plant_mode
        if lockstep and not (plant.reached or plant.reach(
                self._command_pub, self._state_pub, self.params.config.wait_for,
                self._pending_since)):
            return  # the first answer waits until it reaches the plant (the timer tries again)
        while (a := self._inbox.next_answer(lockstep)) is not None:
            if isinstance(a, Refused):
                self._refuse(*a)
            else:
                self._answer(a)

    def _answer(self, a: Answer) -> None:
        t_ns, ref = a.t_ns, a.ref
        age = self.reference_age = seconds(t_ns - a.ref_ns)
        if age > self.params.config.reference_timeout:
            self.get_logger().warn(f"reference is stale: the newest is {age:.3f} s old; "
                                   "holding it (is the reference node running?)",
                                   throttle_duration_sec=1.0)
            if self._stale_since is None:
                self._stale_since = t_ns
        elif self._stale_since is not None:
            held = seconds(t_ns - self._stale_since)
            self.get_logger().info(f"reference fresh again (held stale for {held:g} s)",
                                   throttle_duration_sec=1.0)
            self._stale_since = None
        dt = self._inbox.answered(a)
        c = self.controller
        before = c.snapshot()
        e, e_dot, s, u_eq, u_sw, dp = c.update(a.q, a.qdot, ref[0], ref[1], ref[2], dt)
        self._waiting_since = self._pending_since = time.monotonic()
        if not math.isfinite(dp):
            # Finite inputs can still overflow f0 (a state of 1e200 rad). The law's state is put
            # back and the last ΔP held, so the loop goes on and nothing non-finite goes out.
            c.restore(before)
            self._refuse("delta_p computed", f"a non-finite ΔP ({dp!r}) computed for the state "
                         f"at t = {seconds(t_ns):g} s: holding {self._last_dp:g} kPa")
            dp = self._last_dp
        self._last_dp = dp
        self._command_pub.publish(self._command_wire.write(dp))
        self._state_pub.publish(self._state_wire.write(
            seconds(t_ns), e, e_dot, s, u_eq, u_sw, dp, c.law.integral, float(c.law.code),
            ref[0], age, float(self.rejected), c.u_sw_mean))
        self.answered += 1

    def _clock_back(self, jump) -> None:
        self._clock_went_back = True
        self._inbox.clock_ns = 0  # read it again: the old reading would let stale stamps through

    @property
    def mode(self) -> str | None:
        """The plant's time mode, once its answer has come (None until then)."""
        return self._plant_mode.mode

    def _follow(self, mode: str, sender: str, why: str) -> None:
        self.get_logger().info(f"following {sender}: {mode}{why}")
        if mode == REALTIME and self._lower is None:
            # The states' way in (the middleware's threads, the executor's): every thread.
            self._lower = realtime_priority(
                self, self.params.config.realtime_priority, "receive path (every thread)",
                process_threads()) or (lambda: None)
        if self._inbox.pending:
            self._try_answer()

    def _on_watch(self) -> None:
        self._sim_clock.now()  # the clock kept current while no state comes
        self._plant_mode.ask()
        if not self._inbox.pending or self.mode == REALTIME or not self.active:
            return
        waited = time.monotonic() - self._waiting_since
        if waited > 1.0:
            self.get_logger().warn(
                f"lockstep: the state at t = {seconds(self._inbox.pending[0][0]):g} s waits for "
                f"its reference ({self.count_publishers(self._reference_sub.topic_name)} "
                "publisher(s))",
                throttle_duration_sec=2.0)

    def destroy_node(self) -> None:
        if self._lower is not None:
            self._lower()  # the process's threads are not all this node's to keep raised
        self._sim_clock.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``pam-arm-controller``."""
    if answer_help("pam-arm-controller", __doc__, ControllerConfig, args):
        return 0
    return run(lambda context: [ControllerNode(context=context)], args)


if __name__ == "__main__":
    raise SystemExit(main())
