"""Another node's lifecycle state as far as this node knows it: its ``get_state`` service asked
asynchronously at every ``poll()`` (an answer never blocks the executor) and its transition
events, which are newer than any answer to a request sent before them.

What is known is kept by a pure record (``state``: the controller's is
``maglev_control.supervision.DriverState``: ``poll(t_s, service_ready) -> token``,
``answered(token, label)``, ``transition(label)``, ``label``); this module is the ROS side of
it. ``on_change()`` runs after every answer and every event, and after each poll.
"""

from __future__ import annotations

import time
from typing import Callable

from lifecycle_msgs.msg import State, TransitionEvent
from lifecycle_msgs.srv import GetState
from rclpy.event_handler import SubscriptionEventCallbacks

from maglev_ros import contract

_LABELS = {
    State.PRIMARY_STATE_UNKNOWN: "unknown", State.PRIMARY_STATE_UNCONFIGURED: "unconfigured",
    State.PRIMARY_STATE_INACTIVE: "inactive", State.PRIMARY_STATE_ACTIVE: "active",
    State.PRIMARY_STATE_FINALIZED: "finalized", State.TRANSITION_STATE_CONFIGURING: "configuring",
    State.TRANSITION_STATE_CLEANINGUP: "cleaningup",
    State.TRANSITION_STATE_SHUTTINGDOWN: "shuttingdown",
    State.TRANSITION_STATE_ACTIVATING: "activating",
    State.TRANSITION_STATE_DEACTIVATING: "deactivating",
    State.TRANSITION_STATE_ERRORPROCESSING: "errorprocessing",
}


def state_label(state: State) -> str:
    """The label of a lifecycle state (lifecycle_msgs/State)."""
    return _LABELS.get(state.id) or state.label or f"state {state.id}"


class LifecycleWatch:
    """``node``'s view of the lifecycle node whose services and topics are ``get_state`` and
    ``transition_event`` (relative names follow the namespace). ``failed(where, exc)``: a
    callback raised (counted by the node, never its end)."""

    def __init__(self, node, state, get_state: str, transition_event: str,
                 on_change: Callable[[], None],
                 failed: Callable[[str, BaseException], None]) -> None:
        self.state, self.on_change, self.failed = state, on_change, failed
        self._client = node.create_client(GetState, get_state)
        self._future = None
        self.subscription = node.create_subscription(
            TransitionEvent, transition_event, self._on_event, contract.QOS,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))

    def poll(self) -> None:
        """Ask for the state if the record says so (a request given up is dropped)."""
        try:
            token = self.state.poll(time.monotonic(), self._client.service_is_ready())
            if token is not None:
                old = self._future
                if old is not None and not old.done():  # given up: its answer is dropped
                    self._client.remove_pending_request(old)
                    old.cancel()
                fut = self._future = self._client.call_async(GetState.Request())
                fut.add_done_callback(lambda f, k=token: self._on_answer(f, k))
            self.on_change()
        except Exception as exc:  # noqa: BLE001 -- a timer never ends the node
            self.failed("lifecycle_poll", exc)

    def _on_answer(self, fut, token: int) -> None:
        try:
            if fut.cancelled():
                return
            res = fut.result()
            self.state.answered(token, None if res is None else state_label(res.current_state))
            self.on_change()
        except Exception as exc:  # noqa: BLE001
            self.failed("lifecycle_state", exc)

    def _on_event(self, msg: TransitionEvent) -> None:
        try:
            self.state.transition(state_label(msg.goal_state))
            self.on_change()
        except Exception as exc:  # noqa: BLE001
            self.failed("transition_event", exc)
