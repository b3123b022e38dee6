"""A single-threaded executor with a short path for the stack's 1 kHz loops.

rclpy's SingleThreadedExecutor rebuilds the wait set through several Python layers, wraps every
callback in a coroutine task and wakes twice per callback; on the two-core development machine
that is ~0.25 ms of CPU per callback, and three 1 kHz nodes need three callbacks per
millisecond. ``LeanExecutor`` keeps the same semantics for what the maglev nodes use (timers,
subscriptions, services, clients with futures, guard conditions; one thread, callbacks in wait
order) and calls the callbacks directly. A node with other waitables (actions, QoS-event
handlers) makes it fall back to the stock implementation for that wake-up.

Per wake-up it re-adds only what can be ready: the entity lists, their handles and the rmw wait
sets are kept until a node's entities change, and the services join the wait at most every
``SERVICE_POLL_S`` (a request is answered within that; the wait is cut short for it). On the
development machine a wake-up of a node with 7 services went from ~68 to ~21 us of CPU.
"""

from __future__ import annotations

import inspect
import time
from typing import Callable, List

from rclpy.exceptions import InvalidHandle
from rclpy.executors import (ExternalShutdownException, ShutdownException,
                             SingleThreadedExecutor)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

#: Services (parameters, lifecycle, levitate/land) are waited on at most this often [s]: each
#: one in the wait set costs ~5 us of CPU at every wake-up, and a 1 kHz node with 9-12 of them
#: would spend ~60 us a cycle on them; a request waits at most this long for its turn.
SERVICE_POLL_S = 0.01


class _Snapshot:
    """The entities of the executor's nodes as (entity, handle pointer) pairs, their handles,
    and two wait sets: all entities, and all but the services."""

    def __init__(self, signature, nodes, own_guards, context) -> None:
        self.signature = signature
        self.subs = [(e, e.handle.pointer) for n in nodes for e in n._subscriptions]
        self.timers = [(e, e.handle.pointer) for n in nodes for e in n._timers]
        self.clients = [(e, e.handle.pointer) for n in nodes for e in n._clients]
        self.services = [(e, e.handle.pointer) for n in nodes for e in n._services]
        self.guards = [(e, e.handle.pointer) for n in nodes for e in n._guards]
        self.guards += [(g, g.handle.pointer) for g in own_guards]
        self.sub_handles = [e.handle for e, _ in self.subs]
        self.timer_handles = [e.handle for e, _ in self.timers]
        self.client_handles = [e.handle for e, _ in self.clients]
        self.service_handles = [e.handle for e, _ in self.services]
        self.guard_handles = [e.handle for e, _ in self.guards]
        counts = (len(self.subs), len(self.guards), len(self.timers), len(self.clients))
        # rmw wait sets are costly to create: two, made once per set of entities
        self.wait_set_all = _rclpy.WaitSet(*counts, len(self.services), 0, context.handle)
        self.wait_set_hot = _rclpy.WaitSet(*counts, 0, 0, context.handle)


class LeanExecutor(SingleThreadedExecutor):
    """SingleThreadedExecutor with a direct wait-and-dispatch loop (see the module docstring)."""

    _lean_snapshot = None

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._periodic: List[list] = []  # [next deadline (monotonic s), period s, callback]
        self._next_service_poll = 0.0

    def add_periodic(self, callback: Callable[[], None], period_s: float) -> None:
        """Call ``callback`` every ``period_s`` of wall (steady) time, from the wait's timeout
        rather than an rcl timer: an rcl timer wake-up costs ~0.35 ms of CPU here, a timed-out
        wait ~0.05 ms. Missed deadlines are not made up (the next one is one period later)."""
        if not period_s > 0:
            raise ValueError(f"period_s = {period_s!r} is invalid: allowed (0, inf)")
        self._periodic.append([time.monotonic() + period_s, float(period_s), callback])

    def spin(self) -> None:
        try:
            while self._context.ok() and not self._is_shutdown:
                timeout_ns = -1
                if self._periodic:
                    now = time.monotonic()
                    for entry in self._periodic:
                        if now >= entry[0]:
                            nxt = entry[0] + entry[1]
                            entry[0] = nxt if nxt > now else now + entry[1]  # no catching up
                            entry[2]()
                    now = time.monotonic()
                    timeout_ns = max(0, int((min(e[0] for e in self._periodic) - now) * 1e9))
                self.spin_once_lean(timeout_ns)
        except ShutdownException:  # executor.shutdown(): spin ends, as the stock spin does
            pass

    def _snapshot(self, nodes) -> "_Snapshot":
        """The entities of ``nodes`` with their handles and wait sets, rebuilt only when an
        entity list of a node changed (its length or last element)."""
        sig = tuple((id(n), *((len(lst), id(lst[-1]) if lst else 0) for lst in (
            n._subscriptions, n._timers, n._clients, n._services, n._guards)))
            for n in nodes)
        snap = self._lean_snapshot
        if snap is None or snap.signature != sig:
            snap = self._lean_snapshot = _Snapshot(sig, nodes, (self._guard, self._sigint_gc),
                                                   self._context)
        return snap

    def spin_once_lean(self, timeout_ns: int = -1) -> None:
        nodes = self.get_nodes()
        if any(n._Node__waitables for n in nodes):  # actions, QoS events: the stock path
            self.spin_once(None if timeout_ns < 0 else timeout_ns * 1e-9)
            return
        snap = self._snapshot(nodes)
        now = time.monotonic()
        poll_services = now >= self._next_service_poll
        if poll_services:
            self._next_service_poll = now + SERVICE_POLL_S
            ws = snap.wait_set_all
        else:  # wake for the services by the next poll at the latest
            ws = snap.wait_set_hot
            cap = int((self._next_service_poll - now) * 1e9) + 1
            timeout_ns = cap if timeout_ns < 0 else min(timeout_ns, cap)
        try:
            ws.clear_entities()
            for h in snap.sub_handles:
                ws.add_subscription(h)
            for h in snap.client_handles:
                ws.add_client(h)
            if poll_services:
                for h in snap.service_handles:
                    ws.add_service(h)
            for h in snap.timer_handles:
                ws.add_timer(h)
            for h in snap.guard_handles:
                ws.add_guard_condition(h)
        except (InvalidHandle, _rclpy.RCLError):
            # an entity destroyed but still listed (entity.destroy() without the node's
            # destroy_*): the stock path, which skips it, serves this wake-up; rebuild next time
            self._lean_snapshot = None
            self.spin_once(None if timeout_ns < 0 else timeout_ns * 1e-9)
            return
        ws.wait(timeout_ns)
        if self._is_shutdown:
            raise ShutdownException()
        if not self._context.ok():
            raise ExternalShutdownException()
        if snap.timers:
            ready = ws.get_ready_entities("timer")
            for t, ptr in snap.timers:
                if ptr in ready:
                    try:
                        with t.handle:
                            if not t.handle.is_timer_ready():
                                continue
                            t.handle.call_timer()
                    except InvalidHandle:  # destroyed by an earlier callback of this wake-up
                        continue
                    self._call(t.callback)
        if snap.subs:
            ready = ws.get_ready_entities("subscription")
            for s, ptr in snap.subs:
                if ptr not in ready:
                    continue
                try:
                    with s.handle:
                        taken = s.handle.take_message(s.msg_type, s.raw)
                except InvalidHandle:
                    continue
                if taken is not None:
                    if s._callback_type is s.CallbackType.MessageOnly:
                        self._call(s.callback, taken[0])
                    else:
                        self._call(s.callback, *taken)
        if snap.clients:
            ready = ws.get_ready_entities("client")
            for c, ptr in snap.clients:
                if ptr not in ready:
                    continue
                try:
                    with c.handle:
                        header, response = c.handle.take_response(c.srv_type.Response)
                except InvalidHandle:
                    continue
                if header is not None:
                    try:
                        future = c.get_pending_request(header.request_id.sequence_number)
                    except KeyError:
                        continue  # the request was cancelled
                    future._set_executor(self)
                    future.set_result(response)
        if poll_services and snap.services:
            ready = ws.get_ready_entities("service")
            for s, ptr in snap.services:
                if ptr not in ready:
                    continue
                try:
                    with s.handle:
                        request, header = s.handle.service_take_request(s.srv_type.Request)
                except InvalidHandle:
                    continue
                if header is not None:
                    response = s.callback(request, s.srv_type.Response())
                    if inspect.iscoroutine(response):
                        self.create_task(self._respond_later(s, response, header))
                    else:
                        s.send_response(response, header)
        ready = ws.get_ready_entities("guard_condition")
        if ready:
            for g, ptr in snap.guards:
                if ptr in ready and g.callback is not None:
                    self._call(g.callback)
        if self._tasks:
            self._run_tasks()

    def _call(self, callback, *args) -> None:
        """Run a callback; a coroutine callback becomes a task (as the stock executor awaits)."""
        result = callback(*args)
        if inspect.iscoroutine(result):
            self.create_task(result)

    @staticmethod
    async def _respond_later(service, coroutine, header):
        service.send_response(await coroutine, header)

    def _run_tasks(self) -> None:
        """Future done-callbacks and coroutines scheduled with create_task; an exception in one
        is raised, as the stock executor does."""
        with self._tasks_lock:
            tasks, self._tasks = self._tasks, []
        for task, _, _ in tasks:
            if not task.done() and not task.cancelled() and not task.executing():
                task()
                if task.exception() is not None:
                    raise task.exception()
            if not (task.done() or task.cancelled()):
                with self._tasks_lock:
                    self._tasks.append((task, None, None))
