"""Starting nodes and talking to them: the plumbing behind ``maglev run``, ``maglev up``, the demo
and the integration tests.

Isolation: a stack started here runs in its own ROS_DOMAIN_ID (the user's, if set) with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, so parallel runs on one machine never see each other.
``maglev up`` records its domain and namespace in a small state file, so that the other verbs
(`maglev step`, `topic echo`, ...) started in another shell find the running stack.
"""

from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata
from typing import Dict, List, Mapping, Optional, Sequence

from maglev_bringup.environment import config_path, runtime_dir, transport
from maglev_ros import lifeline

NODES = (("maglev_sim", "plant"), ("maglev_control", "controller"), ("maglev_driver", "driver"))


# --- environment -----------------------------------------------------------------------------

def state_file() -> pathlib.Path:
    return runtime_dir() / "maglev-up.json"


def gone_stack() -> str:
    """If the stack ``maglev up`` recorded is gone (its ``maglev up`` was killed): forget the
    record, so the next verb looks afresh, and say so; else ''."""
    info = recorded_stack()
    if info is None or info["alive"]:
        return ""
    forget_stack()
    return (f"the stack `maglev up` started (pid {info['pid']}, namespace "
            f"{info.get('namespace')}, ROS_DOMAIN_ID {info.get('domain_id')}) is no longer "
            "running: start it again with `maglev up`, or name a stack with --namespace")


def recorded_stack() -> Optional[dict]:
    """What ``maglev up`` recorded (pid, domain_id, namespace) with ``alive``: whether that
    ``maglev up`` still runs (its nodes end with it). None if nothing is recorded."""
    try:
        info = json.loads(state_file().read_text())
        pid = int(info["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    try:
        os.kill(pid, 0)
        info["alive"] = True
    except ProcessLookupError:
        info["alive"] = False
    except OSError:  # another user's process: it exists
        info["alive"] = True
    return info


def forget_stack() -> None:
    """Remove the record of ``maglev up`` (its stack is gone)."""
    try:
        state_file().unlink()
    except OSError:
        pass


def running_stack() -> Optional[dict]:
    """The domain and namespace of a live ``maglev up`` (None if there is none)."""
    info = recorded_stack()
    return info if info is not None and info["alive"] else None


#: The variables ``apply_ros_environment`` sets in this process
ISOLATION_VARIABLES = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                       "FASTRTPS_DEFAULT_PROFILES_FILE")


def ros_environment(domain_id: Optional[int] = None) -> Dict[str, str]:
    """os.environ with the isolation settings: the given domain, else the user's, else the one
    of a running ``maglev up``, else a per-user default (1 + uid % 100); discovery on this host
    only unless the user's range says otherwise, each range on maglev's transport for it
    (``maglev_bringup.environment.transport``: LOCALHOST, or SUBNET with ROS_STATIC_PEERS)."""
    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    elif "ROS_DOMAIN_ID" not in env:
        info = running_stack()
        env["ROS_DOMAIN_ID"] = str(info["domain_id"] if info else 1 + os.getuid() % 100)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        transport(env)
    except ValueError as err:  # a static peer that is no address
        raise RosEnvironmentError(f"ROS_STATIC_PEERS: {err}") from None
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env



def apply_ros_environment(domain_id: Optional[int] = None) -> Dict[str, str]:
    """Set the isolation variables in this process (before rclpy.init)."""
    env = ros_environment(domain_id)
    for key in ISOLATION_VARIABLES:
        if key in env:
            os.environ[key] = env[key]
    return env


class RosEnvironmentError(ValueError):
    """A ROS environment variable with a value ROS would refuse."""


def check_domain_id() -> None:
    """RosEnvironmentError if the user's ROS_DOMAIN_ID is not an integer in [0, 232]."""
    text = os.environ.get("ROS_DOMAIN_ID")
    if text is None or text == "":
        return
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 232:
        raise RosEnvironmentError(f"ROS_DOMAIN_ID = {text!r} is invalid: allowed an integer in "
                                "[0, 232]")


def fresh_domain_id() -> int:
    """A domain for a new stack: the user's if set, else derived from this process."""
    if "ROS_DOMAIN_ID" in os.environ:
        return int(os.environ["ROS_DOMAIN_ID"])
    return 1 + (os.getpid() % 100)



# --- executables -----------------------------------------------------------------------------

def entry_point(package: str, executable: str) -> metadata.EntryPoint:
    """The console script ``executable`` of distribution ``package`` (as ``ros2 run`` finds it)."""
    try:
        dist = metadata.distribution(package)
    except metadata.PackageNotFoundError:
        raise LookupError(f"package {package!r} is not installed") from None
    found = [ep for ep in dist.entry_points if ep.group == "console_scripts"]
    for ep in found:
        if ep.name == executable:
            return ep
    names = ", ".join(sorted(ep.name for ep in found)) or "none"
    raise LookupError(f"no executable {executable!r} in package {package!r} (it has: {names})")


def node_command(package: str, executable: str, ros_args: Sequence[str] = ()) -> List[str]:
    ep = entry_point(package, executable)
    # the starter is watched before the node's imports (seconds on a cold cache); a Ctrl-C
    # that arrives while the node is still importing ends it quietly too; the process ends
    # without the C exit handlers (maglev_ros.node_main.exit_process: a crash in Fast DDS's)
    code = (f"try:\n    from maglev_ros import lifeline\n    lifeline.watch()\n"
            f"    from {ep.module} import {ep.attr}\n    code = {ep.attr}()\n"
            f"except KeyboardInterrupt:\n    code = 0\n"
            f"from maglev_ros import node_main\nnode_main.exit_process(code)")
    return [sys.executable, "-c", code, *(["--ros-args", *ros_args] if ros_args else [])]


def container_command(nodes: Sequence[tuple], activate: bool = False) -> List[str]:
    """The command that runs ``nodes`` [(package, executable, ros_args)] in one process and
    one executor thread (maglev_ros.container), each with its own ROS arguments;
    ``activate``: the container configures and activates the driver itself."""
    argv: List[str] = ["--activate"] if activate else []
    for package, executable, ros_args in nodes:
        argv += ["--node", entry_point(package, executable).module, "--ros-args", *ros_args]
    code = ("try:\n    from maglev_ros import lifeline\n    lifeline.watch()\n"
            "    from maglev_ros import container\n    code = container.main()\n"
            "except KeyboardInterrupt:\n    code = 0\n"
            "from maglev_ros import node_main\nnode_main.exit_process(code)")
    return [sys.executable, "-c", code, *argv]


# --- a stack of node processes ---------------------------------------------------------------

#: How long ``Stack.stop`` gives the driver to exit before it signals the other nodes [s].
DRIVER_FIRST_S = 2.0
#: The name of a one-process stack's process in ``Stack.processes`` (and of its log).
ONE_PROCESS = "stack"
#: How often ``Client.call`` looks whether its service is matched [s].
SERVICE_READY_POLL_S = 0.005

@dataclass
class Stack:
    """The three nodes as processes. ``start()``, then ``activate_driver()`` (from a client
    node), ``stop()`` sends SIGINT and waits (SIGKILL after a timeout). ``one_process``: the
    nodes ``start()`` is given run in one process and one executor thread, named
    ``ONE_PROCESS`` in ``processes`` (maglev_ros.container)."""

    domain_id: int = field(default_factory=fresh_domain_id)
    lockstep: bool = False
    namespace: Optional[str] = None
    params: Dict[str, Dict[str, object]] = field(default_factory=dict)
    log_dir: Optional[pathlib.Path] = None
    processes: Dict[str, subprocess.Popen] = field(default_factory=dict)
    one_process: bool = False
    #: one_process: the container activates the driver itself (the launch file's way)
    activate_in_process: bool = False
    #: nodes run on another host: the node's name and the command prefix that runs there
    #: (``ip netns exec NS``, maglev_tools.netns; three processes only)
    elsewhere: Dict[str, List[str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.namespace:
            self.namespace = "/" + self.namespace.strip("/")  # remaps need an absolute one

    def args_for(self, name: str) -> List[str]:
        args = ["--params-file", str(config_path())]
        if self.namespace:
            args += ["-r", f"__ns:={self.namespace}"]
        if self.lockstep:
            args += ["-p", "mode:=lockstep"] if name == "plant" else ["-p", "use_sim_time:=true"]
        for key, value in self.params.get(name, {}).items():
            args += ["-p", f"{key}:={_param_text(value)}"]
        return args

    def start(self, which: Sequence[str] = ("plant", "controller", "driver"),
              env: Optional[Mapping[str, str]] = None) -> None:
        """Start the nodes of ``which`` (``env``: variables set for them beside this process's
        environment); each ends when this process ends, however it ends
        (maglev_ros.lifeline)."""
        env = {**ros_environment(self.domain_id), **(env or {}), **lifeline.environment()}
        if self.one_process:
            nodes = [(package, name, self.args_for(name)) for package, name in NODES
                     if name in which]
            self._spawn(ONE_PROCESS, container_command(nodes, self.activate_in_process), env)
            return
        for package, name in NODES:
            if name in which:
                self._spawn(name, [*self.elsewhere.get(name, ()),
                                   *node_command(package, name, self.args_for(name))], env)

    def _spawn(self, name: str, command: List[str], env: Mapping[str, str]) -> None:
        out = subprocess.DEVNULL
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            # a node started again (a restart after a fault) appends to its log
            out = open(self.log_dir / f"{name}.log", "a" if name in self.processes else "w")
        try:
            self.processes[name] = subprocess.Popen(command, env=env, stdout=out,
                                                    stderr=subprocess.STDOUT,
                                                    start_new_session=True)
        finally:
            if out is not subprocess.DEVNULL:
                out.close()  # the child has its own copy

    def alive(self) -> Dict[str, bool]:
        return {n: p.poll() is None for n, p in self.processes.items()}

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        self.processes[name].send_signal(sig)
        self.processes[name].wait(timeout=10)

    def stop(self, timeout_s: float = 10.0) -> Dict[str, int]:
        """SIGINT to every node, the driver first: its outputs end with it (0 A), and only
        then do its commands stop. Signalled together, a driver that took longer to wind down
        than its command timeout saw the commands stop first and tripped (an ERROR for a
        normal stop; a node takes tens of milliseconds to leave after SIGINT). The others
        follow once it has exited, or after DRIVER_FIRST_S; SIGKILL for any still running
        after ``timeout_s``. The exit codes by node."""
        deadline = time.monotonic() + timeout_s
        first = self.processes.get("driver")
        if first is not None and first.poll() is None:
            first.send_signal(signal.SIGINT)
            try:
                first.wait(timeout=max(0.1, min(DRIVER_FIRST_S, deadline - time.monotonic())))
            except subprocess.TimeoutExpired:
                pass  # the others are stopped anyway; it is waited for (or killed) below
        for p in self.processes.values():
            if p is not first and p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {}
        for name, p in self.processes.items():
            try:
                codes[name] = p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = p.wait()
        return codes


def _param_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


# --- a client node for service calls ---------------------------------------------------------

class Client:
    """A small rclpy node in this process for lifecycle, parameter and Trigger calls, hidden
    by default (a name starting with "_", as ros2cli's own nodes). rclpy must be initialised
    (``apply_ros_environment`` first)."""

    def __init__(self, name: str = "_maglev_cli", namespace: str = "/maglev", context=None):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.namespace = namespace.rstrip("/") or "/"
        self.node = rclpy.create_node(name + f"_{os.getpid()}", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._clients: Dict[tuple, object] = {}

    def spin_until(self, condition, timeout_s: float = 30.0) -> bool:
        """Spin until ``condition()`` holds (True) or ``timeout_s`` of wall time (False)."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def wait_for_nodes(self, names: Sequence[str], timeout_s: float = 30.0) -> bool:
        """Spin until every node of ``names`` (in this namespace) is in the graph."""
        want = {(n, self.namespace) for n in names}
        return self.spin_until(
            lambda: want <= set(self.node.get_node_names_and_namespaces()), timeout_s)

    def wait_for_publishers(self, topics: Sequence[str], timeout_s: float = 30.0) -> bool:
        """Spin until every topic of ``topics`` (relative: in this namespace) has a publisher:
        a node is in the graph as soon as it is created, its publishers once it is built."""
        return self.spin_until(
            lambda: all(self.node.count_publishers(self.name(t)) > 0 for t in topics), timeout_s)

    def name(self, relative: str) -> str:
        """``relative`` in this namespace (an absolute name stays as it is)."""
        if relative.startswith("/"):
            return relative
        return f"{self.namespace}/{relative}" if self.namespace != "/" else f"/{relative}"

    def _client(self, srv_type, name: str):
        """The client of service ``name`` (made at its first call, kept: a new client has to be
        matched with its server again)."""
        cli = self._clients.get((srv_type, name))
        if cli is None:
            cli = self._clients[(srv_type, name)] = self.node.create_client(srv_type, name)
        return cli

    def call(self, srv_type, service: str, request, timeout_s: float = 10.0):
        name = self.name(service)
        cli = self._client(srv_type, name)
        # rclpy's wait_for_service looks every 0.25 s: each call of a fresh client took that
        deadline = time.monotonic() + timeout_s
        while not (self.node.context.ok() and cli.service_is_ready()):
            if time.monotonic() > deadline or not self.node.context.ok():
                raise TimeoutError(f"service {name} is not available")
            time.sleep(SERVICE_READY_POLL_S)
        future = cli.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            cli.remove_pending_request(future)  # an answer that comes later is dropped
            raise TimeoutError(f"service {name} did not answer in {timeout_s} s")
        return future.result()

    def lifecycle(self, node: str, transition: str, timeout_s: float = 10.0) -> bool:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        ids = {"configure": Transition.TRANSITION_CONFIGURE,
               "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE,
               "cleanup": Transition.TRANSITION_CLEANUP}
        req = ChangeState.Request()
        req.transition.id = ids[transition]
        return bool(self.call(ChangeState, f"{node}/change_state", req, timeout_s).success)

    def lifecycle_state(self, node: str, timeout_s: float = 10.0) -> str:
        from lifecycle_msgs.srv import GetState
        return self.call(GetState, f"{node}/get_state", GetState.Request(),
                         timeout_s).current_state.label

    def activate_driver(self, timeout_s: float = 20.0) -> None:
        state = self.lifecycle_state("driver", timeout_s)
        if state == "unconfigured" and not self.lifecycle("driver", "configure", timeout_s):
            raise RuntimeError("the driver refused to configure (see its log)")
        if self.lifecycle_state("driver", timeout_s) == "inactive" and not self.lifecycle(
                "driver", "activate", timeout_s):
            raise RuntimeError("the driver refused to activate (see its log)")

    def levitate(self, timeout_s: float = 30.0, retry_s: float = 0.2):
        """Ask the controller to levitate until it accepts (it refuses while it has no sample
        yet, its loop is not yet at its rate, or it is still releasing after a trip);
        the last answer (``success``, ``message``) after at most ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            try:
                res = self.trigger("controller/levitate", timeout_s=max(0.5, min(10.0, left)))
            except TimeoutError:  # no answer (yet): asked again while there is time
                if time.monotonic() + retry_s > deadline:
                    raise
                continue
            if res.success or time.monotonic() + retry_s > deadline:
                return res
            self.spin_until(lambda: False, retry_s)

    def trigger(self, service: str, timeout_s: float = 10.0):
        from std_srvs.srv import Trigger
        return self.call(Trigger, service, Trigger.Request(), timeout_s)

    def set_parameters(self, node: str, values: Dict[str, object], atomic: bool = False,
                       timeout_s: float = 10.0):
        """(successful, reason) per parameter, or one pair for an atomic set."""
        from rcl_interfaces.srv import SetParameters, SetParametersAtomically
        from rclpy.parameter import Parameter
        params = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        if atomic:
            req = SetParametersAtomically.Request(parameters=params)
            r = self.call(SetParametersAtomically, f"{node}/set_parameters_atomically", req,
                          timeout_s).result
            return [(r.successful, r.reason)]
        req = SetParameters.Request(parameters=params)
        return [(r.successful, r.reason) for r in
                self.call(SetParameters, f"{node}/set_parameters", req, timeout_s).results]

    def list_parameters(self, node: str, timeout_s: float = 10.0) -> List[str]:
        """The names of ``node``'s parameters, sorted."""
        from rcl_interfaces.srv import ListParameters
        res = self.call(ListParameters, f"{node}/list_parameters", ListParameters.Request(),
                        timeout_s)
        return sorted(res.result.names)

    def get_parameters(self, node: str, names: Sequence[str], timeout_s: float = 10.0):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        res = self.call(GetParameters, f"{node}/get_parameters",
                        GetParameters.Request(names=list(names)), timeout_s)
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}

    def close(self) -> None:
        """Destroy the node and the executor (its guard conditions belong to the context:
        left to the garbage collector after the context shut down, they fail to destroy)."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown(timeout_sec=0)
