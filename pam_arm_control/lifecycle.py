"""A managed node (``rclpy.lifecycle``), as a ros2_control controller is one: unconfigured →
inactive → active, driven over the standard lifecycle services (``<node>/get_state``,
``<node>/change_state``, ``<node>/get_available_transitions``; ``pam-arm lifecycle``, or
``ros2 lifecycle`` on a full install).

:class:`ManagedNode` keeps the state machine and its services; a subclass says what each
transition does in the hooks ``configure``, ``activate``, ``deactivate``, ``cleanup`` (also
run on shutdown and after an error) and reads :attr:`ManagedNode.active` to know whether it
may act. A transition that is not valid from the current state is refused with the reason
logged, the state kept.
"""

from __future__ import annotations

import traceback

from lifecycle_msgs.srv import ChangeState
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from pam_arm_common.ros.internals import (
    destroy_state_machine,
    intercept_change_state,
    lifecycle_state,
    lifecycle_transitions,
)

__all__ = ["ManagedNode", "PRIMARY_GOALS"]

SUCCESS, ERROR = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.ERROR

#: The transition state a transition passes through → the primary state it ends in (when its
#: callback succeeds): what a user means by a transition's goal.
PRIMARY_GOALS = {"configuring": "inactive", "cleaningup": "unconfigured",
                 "activating": "active", "deactivating": "inactive",
                 "shuttingdown": "finalized"}


class ManagedNode(LifecycleNode):
    """A lifecycle node whose subclass fills in the hooks (see the module docstring)."""

    def __init__(self, node_name: str, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.active = False  #: in the active state: the node does its work
        # rclpy 7.1.6 raises out of the executor for a transition id the current state does
        # not have (any client could end the process so): every request is checked first.
        self._change_state = intercept_change_state(self, self._on_change_state)

    def destroy_node(self) -> None:
        super().destroy_node()
        destroy_state_machine(self)

    # -- what a subclass fills in -----------------------------------------------------

    def configure(self) -> None:
        """Unconfigured → inactive: build what the work needs from the parameters."""

    def activate(self) -> None:
        """Inactive → active: start working (:attr:`active` is already true)."""

    def deactivate(self) -> None:
        """Active → inactive: stop working (:attr:`active` is already false)."""

    def cleanup(self) -> None:
        """→ unconfigured or finalized: drop what ``configure`` built."""

    # -- the state machine ------------------------------------------------------------

    @property
    def lifecycle_state(self) -> str:
        """The current state's label: ``unconfigured``, ``inactive``, ``active``,
        ``finalized`` (or a transition state while a hook runs).
        """
        return lifecycle_state(self)

    def transitions(self) -> dict[str, int]:
        """The transitions valid from the current state: label → id."""
        return {label: id_ for id_, label in lifecycle_transitions(self)}

    def start(self, autostart: bool) -> None:
        """The first state: active (configured and activated) with ``autostart``, else
        unconfigured, waiting for a ``configure``.
        """
        if autostart:
            if self.trigger_configure() == SUCCESS:
                self.trigger_activate()
        else:
            self.get_logger().info("autostart is false: unconfigured, waiting for configure")

    def _on_change_state(self, request: ChangeState.Request,
                         response: ChangeState.Response) -> ChangeState.Response:
        wanted, valid = request.transition, self.transitions()
        if (wanted.label not in valid) if wanted.label else (wanted.id not in valid.values()):
            self.get_logger().warn(
                f"refused transition {wanted.label or wanted.id}: not valid from the state "
                f"{self.lifecycle_state} (valid: {', '.join(valid) or 'none'}); state kept")
            response.success = False
            return response
        return self._change_state(request, response)

    def _run(self, hook, state) -> TransitionCallbackReturn:
        """Run ``hook`` for the transition under way from ``state``; say where it went."""
        goal = PRIMARY_GOALS.get(self.lifecycle_state, "unconfigured")
        try:
            hook()
        except Exception:  # rclpy would turn it into ERROR without a word
            self.get_logger().error(f"{hook.__name__} failed ({state.label} → {goal} "
                                    f"refused):\n{traceback.format_exc()}")
            return ERROR
        self.get_logger().info(f"lifecycle: {state.label} → {goal}")
        return SUCCESS

    def on_configure(self, state) -> TransitionCallbackReturn:
        return self._run(self.configure, state)

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.active = True
        code = self._run(self.activate, state)
        if code != SUCCESS:
            self.active = False
            return code
        return super().on_activate(state)  # lifecycle publishers, if any

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.active = False
        code = self._run(self.deactivate, state)
        return super().on_deactivate(state) if code == SUCCESS else code

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        return self._run(self.cleanup, state)

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self.active = False
        return self._run(self.cleanup, state)

    def on_error(self, state) -> TransitionCallbackReturn:
        """A hook failed: back to unconfigured, with nothing of the failed configuration."""
        self.active = False
        return self._run(self.cleanup, state)
