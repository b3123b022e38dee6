"""The node skeleton every maglev node runs (the Jazzy demos' ``main``): watch the process that
started it, build the node (a refused start-up parameter ends it with the reason), put it on its
real-time priority, spin the executor, shut down quietly on Ctrl-C / SIGTERM."""

from __future__ import annotations

from typing import Callable, List, NamedTuple, Optional, Sequence, Tuple

from maglev_ros import scheduling

def middleware_priority(priority: int) -> int:
    """The priority of a node's other middleware threads (discovery, events) for a loop at
    ``priority``: one below the lowest default loop priority, or one below ``priority`` if that
    is lower, so that with the default priorities no node's discovery burst preempts any
    node's loop. (It knows the defaults, not the other nodes' settings: with other priorities
    that holds only where every loop is at 50 or above.)"""
    return max(1, min(priority, min(scheduling.REALTIME_PRIORITIES.values())) - 1)


def realtime_priority(node, priority: int, simulated_time: bool) -> int:
    """The priority ``run_node`` is to apply for the node's ``realtime_priority`` (declared and
    checked by its table), and what is in effect in ``node.scheduling``. On simulated time
    (lockstep: the plant's mode, use_sim_time for the others) it is 0: that loop has no
    deadlines and runs as fast as it can, so a real-time priority would only take the cores
    from every other process."""
    priority = scheduling.check_priority(priority)
    node.scheduling = ("normal scheduler (realtime_priority 0)" if priority == 0 else
                       "normal scheduler (realtime_priority is applied by the node's main)")
    if simulated_time and priority:
        node.scheduling = (f"normal scheduler: on simulated time (lockstep) realtime_priority "
                           f"{priority} is not applied")
        return 0
    return priority


def apply_realtime_priority(node, priority: int) -> str:
    """Put the node's process on SCHED_FIFO ``priority`` (0: no change); logs what is in
    effect (a warning naming the reason if the system refused) and keeps it in
    ``node.scheduling`` for the diagnostics."""
    ok = True
    if priority:
        ok, node.scheduling = scheduling.apply_priority(priority, middleware_priority(priority))
    (node.get_logger().info if ok else node.get_logger().warning)(
        f"scheduling: {node.scheduling}")
    return node.scheduling


class Component(NamedTuple):
    """What a node module gives to a process that runs it: the node class (built with
    rclpy Node keyword arguments) and ``warm()``, which compiles or loads its numerics."""

    factory: Callable[..., object]
    warm: Optional[Callable[[], None]] = None

    def main(self, args=None) -> int:
        """The node alone in its process (``ros2 run``): ``run_node``."""
        return run_node(self.factory, args, warm=self.warm)

    def run(self) -> None:
        """The console script (``ros2 run``, the launch file): ``main``, then the end of the
        process without the C exit handlers (``exit_process``)."""
        exit_process(self.main())


def run_node(factory, args=None, warm=None) -> int:
    """Run the node ``factory()`` builds until Ctrl-C, SIGTERM or the end of its starter: the
    process of one node (``ros2 run``). Returns what ``run_nodes`` returns."""
    return run_nodes([(Component(factory, warm), None)], args)


def run_nodes(components: Sequence[Tuple[Component, Optional[List[str]]]], args=None,
              activate: bool = False) -> int:
    """Run nodes in this process on one executor thread until Ctrl-C, SIGTERM or the end of
    the starter: ``components`` [(component, its node-local ``--ros-args`` or None)].

    Each ``warm()`` runs first, before the nodes join the graph, so that no cycle waits for
    the compiler. A node may list ``periodic`` [(callback, period_s)] (wall-clock loops),
    ``polled`` [subscription] (messages it takes itself) and ``cold`` [subscription] (rare
    inputs the executor waits for only at its services' poll); with more than one node, each that
    has ``share_thread()`` is told first that it shares the thread (no callback of it may
    wait for another's). The process takes the highest of the nodes' ``realtime_priority``:
    one thread runs every stage. The nodes are destroyed in reverse order (the driver, listed
    last, first: its outputs end with it). ``activate``: every lifecycle node is configured and
    activated before the executor spins. Returns 0, or 1 when a node refuses its start-up
    parameters (ValueError, printed with the reason)."""
    import gc
    import sys

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.lifecycle import TransitionCallbackReturn

    from maglev_ros import lifeline, rclpy_adapter

    try:
        lifeline.watch()
    except ValueError as err:
        print(f"{_name(components[0][0])}: {err}", file=sys.stderr)
        return 1
    for component, _ in components:
        if component.warm is not None and warm_until_signal(component.warm):
            return 0
    signals = note_signals()  # before rclpy's handlers, which then call these after theirs
    rclpy.init(args=args)  # from here on rclpy's handlers shut the context down on a signal
    nodes: List = []
    executor = None
    try:
        for component, cli_args in components:
            try:
                nodes.append(component.factory() if cli_args is None else
                             component.factory(cli_args=["--ros-args", *cli_args]))
            except (ValueError, ParameterException) as err:  # a refused start-up parameter
                print(f"{_name(component)}: invalid parameter: {err}", file=sys.stderr)
                return 1
        if len(nodes) > 1:
            for node in nodes:
                if hasattr(node, "share_thread"):
                    node.share_thread()
        first = max(nodes, key=lambda n: n.realtime_priority)
        scheduling_text = apply_realtime_priority(first, first.realtime_priority)
        executor, kind = rclpy_adapter.make_executor()
        for node in nodes:
            node.scheduling = scheduling_text
            node.executor_kind = kind
            executor.add_node(node)
            for callback, period_s in getattr(node, "periodic", ()):
                executor.add_periodic(node, callback, period_s)
            for sub in getattr(node, "polled", ()):
                executor.poll_only(sub)
            for sub in getattr(node, "cold", ()):
                executor.cold(sub)
        if kind != "lean executor":
            nodes[0].get_logger().warning(f"executor: {kind}")
        if activate:
            for node in nodes:
                # a lifecycle node; one whose configure fails stays unconfigured, and says why
                if (hasattr(node, "trigger_configure")
                        and node.trigger_configure() == TransitionCallbackReturn.SUCCESS):
                    node.trigger_activate()
        # Everything built so far (modules, nodes, tables) lives as long as the process: out
        # of the collector's sight, so that a full collection during the loop does not walk it
        gc.collect()
        gc.freeze()
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok() and not signals:
            raise  # a real error; after a signal or once shutdown began it is only the race
    finally:
        scheduling.normal_scheduler()  # the stop runs on the normal scheduler (its docstring)
        try:
            for node in reversed(nodes):
                node.destroy_node()  # its participant goes with it: its peers see it leave
        finally:
            if executor is not None:
                executor.shutdown()
            rclpy.try_shutdown()
    return 0


def _name(component: Component) -> str:
    return getattr(component.factory, "__name__", "node")


def warm_until_signal(warm) -> bool:
    """Run ``warm()``; True if SIGINT or SIGTERM came meanwhile (it is cut short then).

    A Ctrl-C during the compiler's work may raise its KeyboardInterrupt inside one of the C
    library's callbacks into Python (llvmlite's object cache), where Python prints "Exception
    ignored on calling ctypes callback function" and goes on: the node then started and ran
    until it was killed. The signal is noted here before it is raised, so it is never lost.
    Outside the main thread (a test's ``main()`` in a thread) no signal reaches Python code,
    and ``warm()`` simply runs."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        warm()
        return False
    came = []

    def handler(signum, frame):
        came.append(signum)
        raise KeyboardInterrupt

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        warm()
    except KeyboardInterrupt:
        return True
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    return bool(came)


def note_signals() -> List[int]:
    """Note each SIGINT and SIGTERM this process receives from now on in the list returned
    (SIGINT then raises KeyboardInterrupt, as Python's own handler does); in the main thread
    only, where signal handlers can be set, and before ``rclpy.init``, whose handlers keep
    these and call them after their own.

    rclpy shuts the context down on a signal in a thread of its own, so ``rclpy.ok()`` may
    still be true when the KeyboardInterrupt lands, and it may land inside rclpy's conversion
    of a taken message (its class's ``__init__`` runs Python code), where pybind11 turns it
    into a RuntimeError ("Unable to convert call argument '0' to Python object"). The list
    tells ``run_nodes`` that such an error is the stop, not a fault."""
    import signal
    import threading

    came: List[int] = []
    if threading.current_thread() is not threading.main_thread():
        return came

    def on_sigint(signum, frame):
        came.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_sigint)
    signal.signal(signal.SIGTERM, lambda signum, frame: came.append(signum))
    return came


def exit_process(code) -> None:
    """End a node's process with ``code`` (what its ``main`` returned) without running the C
    exit handlers: at ``exit()`` Fast DDS's participant factory (a static object) deletes what
    is left of the middleware while its threads still run, and a node that had shut down cleanly
    died there now and then with SIGSEGV or SIGABRT (a heap corrupted in ~UDPChannelResource,
    called from ~DomainParticipantFactory under exit(): a core of the driver). Everything the
    node owns has been destroyed by then (``run_node``); stdout and stderr are flushed first."""
    import os
    import sys

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code if isinstance(code, int) else (0 if code is None else 1))
