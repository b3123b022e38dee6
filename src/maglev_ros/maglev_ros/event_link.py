"""A node's end of the scenario events (maglev_ros.events): it takes the events sent to it on
``scenario/events``, answers each on ``scenario/status`` (accepted or refused, then applied or
failed), and applies the due ones when its cycle calls ``apply_due(now_ns)``."""

from __future__ import annotations

from typing import Callable, Optional

from rclpy.parameter import Parameter
from std_msgs.msg import String

from maglev_ros import contract, events


class EventLink:
    """``apply(event)`` carries out an event of a kind other than ``parameter`` (ValueError with
    the reason when it cannot); ``parameter`` events set the node's parameter through its own
    checks. ``counts`` go to the node's diagnostics."""

    def __init__(self, node, who: str,
                 apply: Optional[Callable[[events.Event], None]] = None) -> None:
        self._node = node
        self._apply = apply
        self.schedule = events.Schedule(who)
        self.counts = {"events_accepted": 0, "events_refused": 0, "events_applied": 0,
                       "events_failed": 0}
        self.last_problem = ""
        self._status = node.create_publisher(String, contract.SCENARIO_STATUS,
                                             contract.STATUS_QOS)
        self.subscription = node.create_subscription(String, contract.SCENARIO_EVENTS,
                                                     self._on_event, contract.EVENTS_QOS)

    def _say(self, run, event_id, status: str, t_ns=None, reason: str = "") -> None:
        msg = String()
        msg.data = events.status_json(self.schedule.node, run, event_id, status, t_ns, reason)
        self._status.publish(msg)

    def _on_event(self, msg: String) -> None:
        try:
            event = events.from_json(msg.data)
        except ValueError as err:
            self.counts["events_refused"] += 1
            self.last_problem = str(err)
            self._say(None, None, "refused", reason=str(err))
            return
        if event.node != self.schedule.node:
            return  # another node's
        try:
            if self.schedule.add(event):
                self.counts["events_accepted"] += 1
                self._say(event.run, event.id, "accepted")
        except ValueError as err:
            self.counts["events_refused"] += 1
            self.last_problem = str(err)
            self._say(event.run, event.id, "refused", reason=str(err))

    def apply_due(self, now_ns: int) -> int:
        """Apply the events whose time has come by node-clock ``now_ns``; how many were."""
        if self.schedule.next_t_ns is None or self.schedule.next_t_ns > now_ns:
            return 0
        due = self.schedule.due(now_ns)
        for event in due:
            try:
                if event.kind == "parameter":
                    self._set_parameter(event)
                elif self._apply is None:
                    raise ValueError(f"{self.schedule.node} does not do {event.kind}")
                else:
                    self._apply(event)
            except Exception as err:  # noqa: BLE001 -- each event answered; the node goes on
                self.counts["events_failed"] += 1
                self.last_problem = f"event {event.id} ({event.kind} {event.name}): {err}"
                self._say(event.run, event.id, "failed", now_ns, str(err))
                continue
            self.counts["events_applied"] += 1
            self._say(event.run, event.id, "applied", now_ns)
        return len(due)

    def _set_parameter(self, event: events.Event) -> None:
        node = self._node
        if not node.has_parameter(event.name):
            raise ValueError(f"{event.name} is not a parameter of {node.get_fully_qualified_name()}")
        value = event.value
        kind = node.get_parameter(event.name).type_
        if kind == Parameter.Type.DOUBLE and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        elif (kind == Parameter.Type.DOUBLE_ARRAY and isinstance(value, list)
              and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
            value = [float(v) for v in value]
        try:
            result = node.set_parameters([Parameter(event.name, value=value)])[0]
        except Exception as err:  # noqa: BLE001 -- rclpy's type and range errors
            raise ValueError(str(err)) from None
        if not result.successful:
            raise ValueError(result.reason or "refused")

