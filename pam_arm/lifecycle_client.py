"""``pam-arm lifecycle``: a managed node's state over the standard ``lifecycle_msgs`` services
(``<node>/get_state``, ``<node>/get_available_transitions``, ``<node>/change_state``), as
``ros2 lifecycle get|list|set`` uses them, so it works on any managed ROS 2 node.

For example::

    pam-arm lifecycle get pam_arm_controller             active
    pam-arm lifecycle list pam_arm_controller            deactivate (active → inactive) ...
    pam-arm lifecycle set pam_arm_controller deactivate  deactivate: active → inactive

Exit codes: 0 done; 1 the node was not found, did not answer, or failed the transition;
2 a transition the node does not offer from its state (the error lists those it offers).
"""

from __future__ import annotations

import sys

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState

from pam_arm.client_node import ClientNode
from pam_arm_common.ros.process import run
from pam_arm_control.lifecycle import PRIMARY_GOALS

__all__ = ["ACTIONS", "LifecycleClientNode", "lifecycle_command"]

ACTIONS = ("get", "list", "set")


class LifecycleClientNode(ClientNode):
    """Runs one ``pam-arm lifecycle`` action against node ``remote``, then completes
    ``finished`` with the exit code of the module docstring.
    """

    awaited = "lifecycle services"

    def __init__(self, action: str, remote: str, transition: str | None = None,
                 timeout: float = 5.0, **kwargs) -> None:
        super().__init__("lifecycle", remote, timeout, **kwargs)
        self._action, self._transition = action, transition
        base = remote.rstrip("/")
        # change_state first: the discovery data of a participant arrive in the order its
        # endpoints were made, so once get_state has answered, the node has matched the
        # reader of change_state's answer too (an answer sent before that is lost).
        self._change_state = self.create_client(ChangeState, f"{base}/change_state")
        self._offered = self.create_client(GetAvailableTransitions,
                                           f"{base}/get_available_transitions")
        self._get_state = self.create_client(GetState, f"{base}/get_state")

    def _ready(self) -> bool:
        return all(c.service_is_ready()
                   for c in (self._get_state, self._offered, self._change_state))

    def _ask(self) -> None:
        self._then(self._get_state.call_async(GetState.Request()), self._got_state)

    def _got_state(self, answer: GetState.Response) -> None:
        state = answer.current_state.label
        if self._action == "get":
            return self._finish(0, state)
        self._then(self._offered.call_async(GetAvailableTransitions.Request()),
                   lambda offered: self._listed(state, offered))

    def _listed(self, state: str, answer: GetAvailableTransitions.Response) -> None:
        offered = {d.transition.label: d.transition for d in answer.available_transitions}
        goals = {d.transition.label: PRIMARY_GOALS.get(d.goal_state.label, d.goal_state.label)
                 for d in answer.available_transitions}
        if self._action == "list":
            return self._finish(0, "\n".join(f"{label} ({state} → {goal})"
                                             for label, goal in goals.items()))
        wanted = offered.get(self._transition)
        if wanted is None:
            return self._finish(2, f"error: node {self._remote} has no transition "
                                f"{self._transition!r} from the state {state}; it offers: "
                                f"{', '.join(offered) or 'none'}")
        request = ChangeState.Request(transition=Transition(id=wanted.id, label=wanted.label))
        self._then(self._change_state.call_async(request),
                   lambda changed: self._changed(state, changed.success))

    def _changed(self, state: str, success: bool) -> None:
        def said(answer: GetState.Response) -> None:
            now = answer.current_state.label
            if success:
                return self._finish(0, f"{self._transition}: {state} → {now}")
            self._finish(1, f"error: node {self._remote} failed the transition "
                         f"{self._transition} (its log says why); it is {now}")

        self._then(self._get_state.call_async(GetState.Request()), said)


def lifecycle_command(action: str, remote: str, transition: str | None = None,
                      timeout: float = 5.0) -> int:
    """Run one ``pam-arm lifecycle`` action against node ``remote``; returns the exit code."""
    if action == "set" and not transition:
        print("error: lifecycle set needs a transition, e.g. activate or deactivate "
              "(pam-arm lifecycle list NODE shows those the node offers)", file=sys.stderr)
        return 2

    def build(context):
        return [LifecycleClientNode(action, remote, transition, timeout, context=context)]

    return run(build)
