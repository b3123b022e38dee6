"""The rclpy side of ``maglev view``: a thread that follows the stack ``maglev up`` recorded,
takes its display topics and diagnostics into a ``view_model.Inbox`` and carries the page's
requests to the stack's own services.

The thread owns an rclpy context of its own in the stack's domain (``rclpy.init(context=...,
domain_id=...)``) with one node and an executor it spins itself. Every ``LOOK_S`` it reads the
record (``process.recorded_stack()``): when the recorded stack changes (another pid, domain or
namespace) or ends, the context is shut down and, for a new stack, made again in its domain.
Every subscription is best effort (the display topics, ``/diagnostics``, the driver's coil
faults), so the view never holds back a publisher of the stack. A request is answered in the
page (accepted, refused with the node's reason, or no answer within ``CALL_TIMEOUT_S``) and
never blocks the page: the caller only queues it. Times in s (wall, monotonic).
"""

from __future__ import annotations

import os
import queue
import threading
import time
from typing import List, NamedTuple, Optional, Tuple

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from maglev_description.machine import COIL_NAMES
from maglev_ros import coil_fault_channel, contract, display
from maglev_ros.display import FaultsSeen
from maglev_tools import process
from maglev_tools.view_model import CONTROLLER_STATUS, Inbox, Request, Status

#: How often the record of ``maglev up`` is read [s].
LOOK_S = 0.5
#: One wait of the executor [s] (the longest a queued request waits to be sent).
SPIN_S = 0.05
#: A service not matched within this is reported unavailable; an answer not come within
#: CALL_TIMEOUT_S is reported missing [s].
READY_WAIT_S = 5.0
CALL_TIMEOUT_S = 10.0


class Target(NamedTuple):
    """A stack to follow: its domain, its namespace and the pid of its ``maglev up`` (None: a
    stack named with ``--namespace`` that nobody recorded)."""

    domain_id: int
    namespace: str
    pid: Optional[int]

    def text(self) -> str:
        up = f" · maglev up pid {self.pid}" if self.pid is not None else ""
        return f"{self.namespace} · ROS_DOMAIN_ID {self.domain_id}{up}"


def find_target(namespace: Optional[str] = None,
                domain_id: Optional[int] = None) -> Tuple[Optional[Target], str]:
    """(the stack to follow, or None and why there is none): the live ``maglev up`` recorded
    (if ``namespace`` is None or its own, and ``domain_id`` is None or its own), else the stack
    ``namespace`` names (default /maglev when ``domain_id`` is given: a stack on another host,
    which no record of this host knows) in ``domain_id``, else in the domain the other verbs
    would use (the user's ``ROS_DOMAIN_ID``, else 1 + uid mod 100)."""
    info = process.recorded_stack()
    ns = None if namespace is None else "/" + namespace.strip("/")
    if (info is not None and info["alive"] and ns in (None, info.get("namespace"))
            and domain_id in (None, int(info["domain_id"]))):
        return Target(int(info["domain_id"]), str(info["namespace"]), int(info["pid"])), ""
    if domain_id is not None:
        return Target(domain_id, ns or contract.NAMESPACE, None), ""
    if ns is not None:
        return Target(int(process.ros_environment()["ROS_DOMAIN_ID"]), ns, None), ""
    if info is None:
        return None, "no stack (none recorded: start one with `maglev up`)"
    return None, f"no stack (the `maglev up` of pid {info['pid']} has ended)"


class _Pending:
    """A request on its way: its client, its future (None: not sent yet) and deadlines."""

    def __init__(self, request: Request, client, message, now_s: float) -> None:
        self.request, self.client, self.message = request, client, message
        self.future = None
        self.ready_by, self.answer_by = now_s + READY_WAIT_S, None


class Connection:
    """A context, a node and an executor in ``target``'s domain: the subscriptions and the
    service clients of the view."""

    def __init__(self, target: Target, inbox: Inbox) -> None:
        self.target, self.inbox = target, inbox
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=target.domain_id)
        try:
            self._build(target, inbox)
        except Exception:
            rclpy.try_shutdown(context=self.context)
            raise

    def _build(self, target: Target, inbox: Inbox) -> None:
        self.node = rclpy.create_node(f"maglev_view_{os.getpid()}", namespace=target.namespace,
                                      context=self.context, start_parameter_services=False,
                                      enable_rosout=False)
        qos = contract.DISPLAY_QOS  # best effort, keep last 10
        n = self.node
        # taken as bytes and decoded here: a malformed message (a flood) is dropped, the link
        # stays up
        n.create_subscription(Float64MultiArray, contract.DISPLAY_PLANT,
                              lambda raw: self._numbers(raw, inbox.put_plant), qos, raw=True)
        n.create_subscription(Float64MultiArray, contract.DISPLAY_CONTROLLER,
                              lambda raw: self._numbers(raw, inbox.put_controller), qos, raw=True)
        n.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics, qos,
                              raw=True)
        n.create_subscription(String, contract.COIL_FAULTS, self._on_coil_faults, qos, raw=True)
        self.faults = FaultsSeen()
        self._controller = f"{target.namespace.rstrip('/')}/{CONTROLLER_STATUS}"
        self._clients = {}
        for service, kind in (("controller/levitate", Trigger), ("controller/land", Trigger),
                              ("controller/set_parameters", SetParameters),
                              ("plant/set_parameters", SetParameters)):
            self._client(kind, service)  # made now: matched by the time the page asks
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self.pending: List[_Pending] = []

    @staticmethod
    def _numbers(raw: bytes, put) -> None:
        msg = display.message(raw, Float64MultiArray)
        if msg is not None:
            put(_label(msg), np.asarray(msg.data))

    def _on_diagnostics(self, raw: bytes) -> None:
        msg = display.message(raw, DiagnosticArray)
        if msg is None:
            return
        statuses = [Status(s.name, _level(s.level), s.message,
                           {kv.key: kv.value for kv in s.values}) for s in msg.status]
        for s in statuses:
            if s.name == self._controller:
                self.faults.controller_status(s.values, time.monotonic())
                self.inbox.put_faults(self.faults.coils, self.faults.sensors)
        self.inbox.put_statuses(statuses)

    def _on_coil_faults(self, raw: bytes) -> None:
        msg = display.message(raw, String)
        try:
            report = coil_fault_channel.decode_report(msg.data, COIL_NAMES) if msg else None
        except ValueError:
            report = None
        if report is None:
            return  # the controller says what is wrong with a report
        self.faults.coil_report(report.coils, time.monotonic())
        self.inbox.put_faults(self.faults.coils, self.faults.sensors)

    def _client(self, kind, service: str):
        if service not in self._clients:
            self._clients[service] = self.node.create_client(kind, service)
        return self._clients[service]

    def request(self, request: Request) -> None:
        if request.kind == "trigger":
            client = self._client(Trigger, f"{request.node}/{request.name}")
            message = Trigger.Request()
        else:
            client = self._client(SetParameters, f"{request.node}/set_parameters")
            message = SetParameters.Request(parameters=[
                Parameter(request.name, value=request.value).to_parameter_msg()])
        self.pending.append(_Pending(request, client, message, time.monotonic()))

    def spin(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)
        now, left = time.monotonic(), []
        for p in self.pending:
            what = p.request.what
            if p.future is None:
                if p.client.service_is_ready():
                    p.future, p.answer_by = p.client.call_async(p.message), now + CALL_TIMEOUT_S
                elif now > p.ready_by:
                    self.inbox.reply(f"{what}: not sent — {p.client.srv_name} is not available "
                                     "(is the stack running?)")
                    continue
                left.append(p)
            elif p.future.done():
                self.inbox.reply(_answer(what, p.future.result()))
            elif now > p.answer_by:
                p.client.remove_pending_request(p.future)
                self.inbox.reply(f"{what}: no answer from {p.client.srv_name} within "
                                 f"{CALL_TIMEOUT_S:g} s")
            else:
                left.append(p)
        self.pending = left

    def close(self) -> None:
        for p in self.pending:
            self.inbox.reply(f"{p.request.what}: no answer — the stack went away")
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown(timeout_sec=0)
        rclpy.try_shutdown(context=self.context)


def _close(conn: Optional[Connection]) -> None:
    """Close ``conn`` (if any) whatever state its context is in; None."""
    if conn is not None:
        try:
            conn.close()
        except Exception:  # noqa: BLE001 -- a context already gone: nothing more to free
            pass
    return None


def _label(msg) -> str:
    return msg.layout.dim[0].label if msg.layout.dim else ""


def _level(level) -> int:
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def _answer(what: str, response) -> str:
    """The reply shown for a Trigger or SetParameters response."""
    if isinstance(response, Trigger.Response):
        return f"{what}: {'accepted' if response.success else 'refused'} — {response.message}"
    result = response.results[0]
    return f"{what}: accepted" if result.successful else f"{what}: refused — {result.reason}"


class Link:
    """The thread: ``start()``, ``submit(request)`` from any thread, ``stop()``."""

    def __init__(self, inbox: Inbox, namespace: Optional[str] = None, find=find_target,
                 domain_id: Optional[int] = None) -> None:
        self.inbox, self.namespace, self._find = inbox, namespace, find
        self.domain_id = domain_id
        self._requests: "queue.SimpleQueue[Request]" = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="maglev-view-link", daemon=True)

    def start(self) -> "Link":
        self._thread.start()
        return self

    def submit(self, request: Request) -> None:
        self._requests.put(request)

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        conn: Optional[Connection] = None
        next_look = 0.0
        while not self._stop.is_set():
            try:
                now = time.monotonic()
                if now >= next_look:
                    next_look = now + LOOK_S
                    conn = self._follow(conn)
                while not self._requests.empty():
                    request = self._requests.get()
                    if conn is None:
                        self.inbox.reply(f"{request.what}: not sent — no stack")
                    else:
                        conn.request(request)
                if conn is None:
                    self._stop.wait(SPIN_S)
                else:
                    conn.spin(SPIN_S)
            except Exception as err:  # noqa: BLE001 -- said in the page; joined afresh
                self.inbox.put_link(f"no stack: the link failed ({type(err).__name__}: {err}); "
                                    "trying again", False)
                conn = _close(conn)
                self._stop.wait(LOOK_S)
        _close(conn)

    def _follow(self, conn: Optional[Connection]) -> Optional[Connection]:
        """The connection to the stack to follow now (``conn`` if it is still that one)."""
        target, why = self._find(self.namespace, self.domain_id)
        if conn is not None and conn.target == target:
            return conn
        conn = _close(conn)
        if target is None:
            self.inbox.put_link(why, False)
            return None
        try:
            conn = Connection(target, self.inbox)
        except Exception as err:  # noqa: BLE001 -- an rcl error: said in the page, tried again
            self.inbox.put_link(f"cannot join {target.text()}: {err}", False)
            return None
        self.inbox.put_link(target.text(), True)
        return conn
