"""Every use of rclpy's internals in the project, in one module, pinned to one rclpy version.

rclpy 7.1 (Jazzy) has no public wait-set or take API, and its ``SingleThreadedExecutor``
rebuilds the wait set through several Python layers, wraps every callback in a coroutine task
and wakes twice per callback: on a two-core machine three 1 kHz nodes cannot afford that
(``maglev bench``'s ring figures compare it). What this module gives, on rclpy's C layer
(``rclpy.impl.implementation_singleton``):

- ``take`` / ``take_all`` / ``SubscriptionWait``: take messages from a subscription outside an
  executor (the plant's tick, the recorder, the CLI's observers) and block on one;
- ``LeanExecutor``: a single-threaded executor that keeps its wait sets until a node's entities
  change, calls callbacks directly, and waits on services and waitables (QoS events) at most
  every ``SERVICE_POLL_S``; periodic wall-clock callbacks from the wait's timeout
  (``add_periodic``) and subscriptions it leaves to the node to take (``poll_only``);
- ``release_state_machine``: what rclpy's ``LifecycleNode.destroy_node`` leaves: its state
  machine, which holds the node, so that a destroyed lifecycle node and its lifecycle services
  stayed in the graph until a garbage collection (a client then found a dead ``get_state``);
- ``make_executor``: that executor where this rclpy is the pinned one and has what it uses
  (``problems()`` says what is missing), else rclpy's stock ``SingleThreadedExecutor``, with the
  same ``add_periodic`` / ``poll_only`` calls (as steady timers and served subscriptions);
  ``MAGLEV_EXECUTOR=stock`` asks for the stock one (tests run both).

Nothing here changes an rclpy entity; futures answered here run their done callbacks at once.
"""

from __future__ import annotations

import inspect
import os
import time
from typing import Callable, List, Optional, Tuple

from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.utilities import get_default_context

#: The rclpy release this module was written against (requirements.txt pins it).
RCLPY_VERSION = "7.1.6"
#: Services (parameters, lifecycle, levitate/land) and waitables are waited on at most this
#: often [s]: each one in the wait set costs CPU at every wake-up; a request waits at most this
#: long for its turn.
SERVICE_POLL_S = 0.01
#: The environment variable that asks for the stock executor ("stock") instead of the lean one.
EXECUTOR_VARIABLE = "MAGLEV_EXECUTOR"

#: What the lean path calls on rclpy's C layer: class -> methods.
_C_API = {
    "WaitSet": ("clear_entities", "add_subscription", "add_guard_condition", "add_timer",
                "add_client", "add_service", "wait", "get_ready_entities"),
    "Subscription": ("take_message", "pointer"),
    "Timer": ("is_timer_ready", "call_timer", "pointer"),
    "Client": ("take_response", "pointer"),
    "Service": ("service_take_request", "pointer"),
    "GuardCondition": ("pointer",),
}


def installed_version() -> str:
    """The version of the rclpy that is imported ('unknown' if no metadata says)."""
    from importlib import metadata
    try:
        return metadata.version("ros-jazzy-rclpy")
    except metadata.PackageNotFoundError:  # a ROS install: the package.xml beside rclpy
        pass
    try:
        from xml.etree import ElementTree

        from ament_index_python.packages import get_package_share_directory
        xml = os.path.join(get_package_share_directory("rclpy"), "package.xml")
        return ElementTree.parse(xml).getroot().findtext("version") or "unknown"
    except Exception:  # noqa: BLE001 -- no ament index: nothing else to ask
        return "unknown"


def problems() -> List[str]:
    """Why the lean path cannot run on this rclpy ([] when it can)."""
    out = []
    version = installed_version()
    if version != RCLPY_VERSION:
        out.append(f"rclpy {version} is not the pinned {RCLPY_VERSION}")
    for cls, methods in _C_API.items():
        obj = getattr(_rclpy, cls, None)
        if obj is None:
            out.append(f"rclpy's C layer has no {cls}")
            continue
        out += [f"rclpy's C {cls} has no {m}" for m in methods if not hasattr(obj, m)]
    return out


# --- taking messages outside an executor ------------------------------------------------------

def take(sub):
    """The next message waiting on subscription ``sub`` as (message, message info), or None;
    taken directly, outside any executor (a raw subscription gives the CDR bytes)."""
    with sub.handle:
        return sub.handle.take_message(sub.msg_type, sub.raw)


def take_all(sub):
    """Every message waiting on ``sub`` now, oldest first, as (message, message info)."""
    while True:
        taken = take(sub)
        if taken is None:
            return
        yield taken


class SubscriptionWait:
    """Block on one subscription outside the executor: ``wait(timeout_s)`` returns when a
    message is ready or after ``timeout_s`` of wall time (a wait set of its own, made once)."""

    def __init__(self, sub, context) -> None:
        self.subscription = sub
        self._ws = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, context.handle)

    def wait(self, timeout_s: float) -> None:
        ws = self._ws
        ws.clear_entities()
        with self.subscription.handle:
            ws.add_subscription(self.subscription.handle)
        ws.wait(max(0, int(timeout_s * 1e9)))


# --- lifecycle nodes -------------------------------------------------------------------------

def release_state_machine(node) -> None:
    """Destroy the lifecycle state machine of ``node`` (a ``rclpy.lifecycle.LifecycleNode``),
    after its ``destroy_node``: rclpy 7.1 keeps it, and with it the node's handle, its
    ``get_state`` / ``change_state`` / ... services and its place in the graph, until the
    node object is garbage collected. A node without one is left as it is."""
    machine = getattr(node, "_state_machine", None)
    if machine is not None:
        machine.destroy_when_not_in_use()


# --- the lean executor ------------------------------------------------------------------------

def _live(entities) -> list:
    """(entity, handle pointer) of the entities whose handle is still valid (one destroyed
    behind its node's back is still listed by it)."""
    out = []
    for e in entities:
        try:
            with e.handle:
                out.append((e, e.handle.pointer))
        except InvalidHandle:
            continue
    return out


def _wants_info(callback) -> bool:
    """A subscription callback of two parameters gets (message, message info), as rclpy
    decides when the subscription is made."""
    try:
        return len(inspect.signature(callback).parameters) >= 2
    except (TypeError, ValueError):
        return False


class _Snapshot:
    """The entities of the executor's nodes with their handles, and two wait sets: everything,
    and all but the services and waitables."""

    def __init__(self, nodes, own_guard, context, excluded, cold=frozenset()) -> None:
        subs = [(s, p, _wants_info(s.callback)) for n in nodes
                for s, p in _live(n.subscriptions) if id(s) not in excluded]
        self.subs = [e for e in subs if id(e[0]) not in cold]  # in every wait
        self.cold = [e for e in subs if id(e[0]) in cold]  # at the services' poll only
        self.all_subs = self.subs + self.cold  # dispatched at a poll
        self.timers = [e for n in nodes for e in _live(n.timers)]
        self.clients = [e for n in nodes for e in _live(n.clients)]
        self.services = [e for n in nodes for e in _live(n.services)]
        self.guards = [e for n in nodes for e in _live(n.guards)]
        self.guards += _live((own_guard,))
        self.waitables = [w for n in nodes for w in n.waitables]
        # the handles, looked up once (a property each in rclpy)
        self.handles = ([e[0].handle for e in self.subs], [c.handle for c, _ in self.clients],
                        [t.handle for t, _ in self.timers], [g.handle for g, _ in self.guards])
        self.cold_handles = [e[0].handle for e in self.cold]
        counts = [len(self.subs), len(self.guards), len(self.timers), len(self.clients)]
        extra = [0, 0, 0, 0, 0, 0]
        for w in self.waitables:
            e = w.get_num_entities()
            for k, v in enumerate((e.num_subscriptions, e.num_guard_conditions, e.num_timers,
                                   e.num_clients, e.num_services, e.num_events)):
                extra[k] += v
        # rmw wait sets are costly to create: two, made once per set of entities
        extra[0] += len(self.cold)
        self.wait_set_all = _rclpy.WaitSet(*(c + x for c, x in zip(counts, extra)),
                                           len(self.services) + extra[4], extra[5],
                                           context.handle)
        self.wait_set_hot = _rclpy.WaitSet(*counts, 0, 0, context.handle)


class LeanExecutor:
    """A single-threaded executor with a short path for the stack's 1 kHz loops: timers,
    subscriptions, services, clients with futures, guard conditions and waitables, one thread,
    callbacks in wait order (module docstring)."""

    def __init__(self, *, context=None) -> None:
        self._context = get_default_context() if context is None else context
        self._nodes: List = []
        self._guard = GuardCondition(None, None, self._context)
        self._context.on_shutdown(self.wake)
        self._shutdown = False
        self._snapshot: Optional[_Snapshot] = None  # None: rebuild before the next wait
        self._excluded: set = set()
        self._cold: set = set()
        self._periodic: List[list] = []  # [next deadline (monotonic s), period s, callback]
        self._next_poll = 0.0
        self._pending: List = []  # coroutines of callbacks that awaited

    # -- the executor interface rclpy's nodes use --

    @property
    def context(self):
        return self._context

    def add_node(self, node) -> bool:
        if node in self._nodes:
            return False
        self._nodes.append(node)
        node.executor = self  # rclpy's setter calls add_node again: a no-op then
        self.wake()
        return True

    def remove_node(self, node) -> None:
        if node in self._nodes:
            self._nodes.remove(node)
            node.executor = None
            self.wake()

    def get_nodes(self) -> list:
        return list(self._nodes)

    def wake(self) -> None:
        """Wake the wait: a node made or destroyed an entity (rclpy's nodes call this for every
        change, so the wait sets are rebuilt then and only then), or the context shut down."""
        self._snapshot = None
        if not self._shutdown:
            self._guard.trigger()

    def shutdown(self, timeout_sec=None) -> bool:
        self._shutdown = True
        for node in list(self._nodes):
            self.remove_node(node)
        self._guard.destroy()
        return True

    # -- what the stack adds --

    def add_periodic(self, node, callback: Callable[[], None], period_s: float) -> None:
        """Call ``callback`` every ``period_s`` of wall (steady) time, from the wait's timeout
        rather than an rcl timer (a timer wake-up costs several times a timed-out wait).
        Missed deadlines are not made up (the next one is one period later)."""
        if not period_s > 0:
            raise ValueError(f"period_s = {period_s!r} is invalid: allowed (0, inf)")
        self._periodic.append([time.monotonic() + period_s, float(period_s), callback])

    def cold(self, sub) -> None:
        """Wait for subscription ``sub`` only at the services' poll (every ``SERVICE_POLL_S``),
        not at every wake-up: a rare input whose few ms of latency matter to no loop (each
        entity in the wait set costs every wake-up)."""
        self._cold.add(id(sub))
        self.wake()

    def poll_only(self, sub) -> None:
        """Leave subscription ``sub`` out of the wait: its node takes its messages itself
        (``take_all``), where it needs them, instead of a wake-up per message."""
        self._excluded.add(id(sub))
        self.wake()

    def spin(self) -> None:
        while self._context.ok() and not self._shutdown:
            timeout_ns = -1
            if self._periodic:
                now = time.monotonic()
                ran = False
                for entry in self._periodic:
                    if now >= entry[0]:
                        nxt = entry[0] + entry[1]
                        entry[0] = nxt if nxt > now else now + entry[1]  # no catching up
                        self._call(entry[2])
                        ran = True
                if ran and (self._shutdown or not self._context.ok()):
                    break  # a callback shut down the context
                now = time.monotonic()
                timeout_ns = max(0, int((min(e[0] for e in self._periodic) - now) * 1e9))
            self._wait_and_dispatch(timeout_ns)
        if not self._context.ok():
            raise ExternalShutdownException()

    def spin_once(self, timeout_sec: Optional[float] = None) -> None:
        self.spin_once_ns(-1 if timeout_sec is None else max(0, int(timeout_sec * 1e9)))

    def spin_once_ns(self, timeout_ns: int = -1) -> None:
        if self._shutdown or not self._context.ok():
            return
        self._wait_and_dispatch(timeout_ns)

    def _wait_and_dispatch(self, timeout_ns: int) -> None:
        snap = self._snapshot
        if snap is None:
            snap = self._snapshot = _Snapshot(self._nodes, self._guard, self._context,
                                              self._excluded, self._cold)
        now = time.monotonic()
        poll = now >= self._next_poll
        if poll:
            self._next_poll = now + SERVICE_POLL_S
            ws = snap.wait_set_all
        else:  # wake for the services by the next poll at the latest
            ws = snap.wait_set_hot
            cap = int((self._next_poll - now) * 1e9) + 1
            timeout_ns = cap if timeout_ns < 0 else min(timeout_ns, cap)
        try:
            ws.clear_entities()
            subs, clients, timers, guards = snap.handles
            add = ws.add_subscription
            for h in subs:
                add(h)
            for h in clients:
                ws.add_client(h)
            add = ws.add_timer
            for h in timers:
                add(h)
            for h in guards:
                ws.add_guard_condition(h)
            if poll:
                for h in snap.cold_handles:
                    ws.add_subscription(h)
                for s, _ in snap.services:
                    ws.add_service(s.handle)
                for w in snap.waitables:
                    w.add_to_wait_set(ws)
        except (InvalidHandle, _rclpy.RCLError):
            # an entity destroyed but still listed by its node: rebuild, try again next time
            self._snapshot = None
            return
        ws.wait(timeout_ns)
        if self._shutdown or not self._context.ok():
            return
        self._dispatch(snap, ws, poll)
        if self._pending:
            self._resume()

    def _dispatch(self, snap: _Snapshot, ws, poll: bool) -> None:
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
        subs = snap.all_subs if poll else snap.subs
        if subs:
            ready = ws.get_ready_entities("subscription")
            for s, ptr, info in subs:
                if ptr not in ready:
                    continue
                try:
                    taken = take(s)
                except InvalidHandle:
                    continue
                if taken is not None:
                    self._call(s.callback, *(taken if info else taken[:1]))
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
                    future.set_result(response)  # its done callbacks run now
        if poll and snap.services:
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
                    self._call(self._serve, s, request, header)
        if poll:
            for w in snap.waitables:
                if w.is_ready(ws):
                    self._call(w.execute, w.take_data())
        ready = ws.get_ready_entities("guard_condition")
        if ready:
            for g, ptr in snap.guards:
                if ptr in ready and g.callback is not None:
                    self._call(g.callback)

    @staticmethod
    async def _serve(service, request, header):
        response = service.callback(request, service.srv_type.Response())
        if inspect.iscoroutine(response):
            response = await response
        service.send_response(response, header)

    def _call(self, callback, *args) -> None:
        """Run a callback; a coroutine runs until it awaits, then from the next wake-up on."""
        result = callback(*args)
        if result is not None and inspect.iscoroutine(result):
            self._step(result)

    def _step(self, coroutine) -> None:
        try:
            coroutine.send(None)
        except StopIteration:
            return
        self._pending.append(coroutine)

    def _resume(self) -> None:
        pending, self._pending = self._pending, []
        for coroutine in pending:
            self._step(coroutine)


# --- choosing the executor --------------------------------------------------------------------

class StockExecutor(SingleThreadedExecutor):
    """rclpy's SingleThreadedExecutor with the stack's additions done on its public API:
    periodic callbacks as steady-clock timers, polled and cold subscriptions served as usual."""

    def add_periodic(self, node, callback: Callable[[], None], period_s: float) -> None:
        from rclpy.clock import Clock, ClockType
        node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def cold(self, sub) -> None:
        """The stock executor waits for every subscription at every wake-up."""

    def poll_only(self, sub) -> None:
        """The stock executor takes every message itself; the callback does the work."""


def make_executor(context=None) -> Tuple[object, str]:
    """(executor, what it is): the lean executor where this rclpy supports it and
    ``MAGLEV_EXECUTOR`` does not ask for the stock one, else the stock one (and why)."""
    if os.environ.get(EXECUTOR_VARIABLE, "lean") == "stock":
        return StockExecutor(context=context), f"stock SingleThreadedExecutor " \
                                               f"({EXECUTOR_VARIABLE}=stock)"
    missing = problems()
    if missing:
        return StockExecutor(context=context), ("stock SingleThreadedExecutor: the lean one "
                                                "needs " + "; ".join(missing))
    return LeanExecutor(context=context), "lean executor"
