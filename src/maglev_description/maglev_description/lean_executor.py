"""A single-threaded executor with a short path for the stack's 1 kHz loops.

rclpy's SingleThreadedExecutor rebuilds the wait set through several Python layers, wraps every
callback in a coroutine task and wakes twice per callback; on the two-core development machine
that is ~0.25 ms of CPU per callback, and three 1 kHz nodes need three callbacks per
millisecond. ``LeanExecutor`` keeps the same semantics for what the maglev nodes use (timers,
subscriptions, services, clients with futures, guard conditions; one thread, callbacks in wait
order) and calls the callbacks directly. A node with other waitables (actions, QoS-event
handlers) makes it fall back to the stock implementation for that wake-up.
"""

from __future__ import annotations

import inspect
import time
from typing import Callable, List

from rclpy.exceptions import InvalidHandle
from rclpy.executors import (ExternalShutdownException, ShutdownException,
                             SingleThreadedExecutor)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy


class LeanExecutor(SingleThreadedExecutor):
    """SingleThreadedExecutor with a direct wait-and-dispatch loop (see the module docstring)."""

    _lean_wait_set = None
    _lean_counts = None

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._periodic: List[list] = []  # [next deadline (monotonic s), period s, callback]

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

    def spin_once_lean(self, timeout_ns: int = -1) -> None:
        nodes = self.get_nodes()
        # Node.waitables is a generator (always truthy): look for an element
        if any(True for node in nodes for _ in node.waitables):
            self.spin_once(None if timeout_ns < 0 else timeout_ns * 1e-9)
            return
        subs, timers, clients, services, guards = [], [], [], [], []
        for node in nodes:
            subs.extend(node.subscriptions)
            timers.extend(node.timers)
            clients.extend(node.clients)
            services.extend(node.services)
            guards.extend(node.guards)
        guards.append(self._guard)
        guards.append(self._sigint_gc)
        counts = (len(subs), len(guards), len(timers), len(clients), len(services))
        ws = self._lean_wait_set
        if ws is None or counts != self._lean_counts:  # rmw wait sets are costly to create
            ws = _rclpy.WaitSet(*counts, 0, self._context.handle)
            self._lean_wait_set, self._lean_counts = ws, counts
        ws.clear_entities()
        for s in subs:
            ws.add_subscription(s.handle)
        for c in clients:
            ws.add_client(c.handle)
        for s in services:
            ws.add_service(s.handle)
        for t in timers:
            ws.add_timer(t.handle)
        for g in guards:
            ws.add_guard_condition(g.handle)
        ws.wait(timeout_ns)
        if self._is_shutdown:
            raise ShutdownException()
        if not self._context.ok():
            raise ExternalShutdownException()
        ready_timers = ws.get_ready_entities("timer")
        ready_subs = ws.get_ready_entities("subscription")
        ready_clients = ws.get_ready_entities("client")
        ready_services = ws.get_ready_entities("service")
        ready_guards = ws.get_ready_entities("guard_condition")
        for t in timers:
            try:
                with t.handle:
                    if t.handle.pointer in ready_timers and t.handle.is_timer_ready():
                        t.handle.call_timer()
                        self._call(t.callback)
            except InvalidHandle:  # destroyed by an earlier callback of this wake-up
                continue
        for s in subs:
            try:
                with s.handle:
                    if s.handle.pointer not in ready_subs:
                        continue
                    taken = s.handle.take_message(s.msg_type, s.raw)
            except InvalidHandle:
                continue
            if taken is not None:
                if s._callback_type is s.CallbackType.MessageOnly:
                    self._call(s.callback, taken[0])
                else:
                    self._call(s.callback, *taken)
        for c in clients:
            try:
                with c.handle:
                    if c.handle.pointer not in ready_clients:
                        continue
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
        for s in services:
            try:
                with s.handle:
                    if s.handle.pointer not in ready_services:
                        continue
                    request, header = s.handle.service_take_request(s.srv_type.Request)
            except InvalidHandle:
                continue
            if header is not None:
                response = s.callback(request, s.srv_type.Response())
                if inspect.iscoroutine(response):
                    self.create_task(self._respond_later(s, response, header))
                else:
                    s.send_response(response, header)
        for g in guards:
            if g.handle.pointer in ready_guards and g.callback is not None:
                self._call(g.callback)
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
