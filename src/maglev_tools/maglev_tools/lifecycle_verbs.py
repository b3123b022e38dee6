"""``maglev lifecycle nodes | get [NODE] | set NODE TRANSITION | list NODE [-a]`` and
``maglev node list | info NODE``: ros2cli's ros2lifecycle and ros2node verbs (the wheels ship no
ros2cli), with ros2cli's output.

The formats are pure functions (``format_*``, ``find_transition``, ``lifecycle_nodes``) on plain
tuples, apart from the rclpy calls (``NodeGraph``, the ``_cmd_*`` handlers). NODE is relative to
the stack's namespace (``driver`` is ``/maglev/driver``) or fully qualified. The client node is
hidden (its name starts with ``_``, as ros2cli's own), so ``node list`` does not show it.

Discovery: there is no daemon holding the graph, so each verb waits until the node it is asked
about is in the graph, or (for a node that is not one of the stack's) until the stack's nodes are
and the graph has been quiet for a moment, or ``--timeout``; then it waits for that node's
endpoints to stop changing, and decides.

Differences from ros2cli: a refused (unknown) or failed transition exits 1 (ros2cli exits 0 after
"Transitioning failed"); error lines are one line, ``maglev lifecycle: reason``, also the list of
the transitions available ("Unknown transition requested, available ones are: deactivate [4],
shutdown [7]"); an unknown node names the nodes that exist.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from typing import Callable, Dict, Iterable, List, NamedTuple, Optional, Sequence, Tuple

from maglev_tools import arg_types

#: ros2cli's prefix of hidden names (rclpy.node.HIDDEN_NODE_PREFIX)
HIDDEN_PREFIX = "_"
#: The client node's name (hidden; process.Client appends the pid).
CLIENT_NAME = "_maglev_cli"
#: How long a verb waits for its node to be discovered, by default [s].
DISCOVERY_WAIT_S = 10.0
#: How long the graph must not change before a verb decides from it [s].
QUIET_S = 0.5
#: How long a node's endpoints must not change before a verb reports them [s].
ENDPOINTS_QUIET_S = 1.0
#: lifecycle_msgs' GetState type, by which ros2cli recognises a lifecycle node.
GET_STATE_TYPE = "lifecycle_msgs/srv/GetState"
#: ros2node's warning for a name shared by several nodes.
NONUNIQUE_WARNING = ('There are {num_nodes} nodes in the graph with the exact name '
                     '"{node_name}". You are seeing information about only one of them.')
DUPLICATES_WARNING = ("WARNING: Be aware that there are nodes in the graph that share an exact "
                      "name, which can have unintended side effects.")

NamesAndTypes = Sequence[Tuple[str, Sequence[str]]]


class TransitionInfo(NamedTuple):
    """A lifecycle_msgs/msg/TransitionDescription: the transition and its start and goal."""

    label: str
    id: int
    start: str
    goal: str


class VerbError(Exception):
    """Shown to the user as one line, ``maglev VERB: reason``; exit code 1."""


# --- pure formatting (ros2cli's output) ------------------------------------------------------

def full_name(name: str, namespace: str) -> str:
    """A node's fully qualified name (ros2node.api.get_node_names)."""
    return namespace + ("" if namespace.endswith("/") else "/") + name


def resolve(node: str, namespace: str) -> str:
    """NODE as the verbs take it: ``driver`` in ``/maglev`` is ``/maglev/driver``; ``/x`` stays
    (as process.Client.name resolves the other verbs' NODE)."""
    if node.startswith("/"):
        return node
    ns = namespace.rstrip("/")
    return f"{ns}/{node}"


def is_hidden(name: str) -> bool:
    """Whether a name is hidden: any of its parts starts with ``_`` (ros2node.api)."""
    return any(part.startswith(HIDDEN_PREFIX) for part in name.split("/"))


def format_node_list(full_names: Iterable[str]) -> str:
    """``ros2 node list``: the names sorted, one per line ("" when there are none)."""
    return "\n".join(sorted(full_names))


def has_duplicates(names: Sequence[str]) -> bool:
    return len(set(names)) < len(names)


def format_names_and_types(names_and_types: NamesAndTypes) -> str:
    """ros2node's ``print_names_and_types``: ``    /name: type, type`` lines; for none, the
    empty line its ``print(*[], sep='\\n')`` prints."""
    return "\n".join(f"    {name}: {', '.join(types)}" for name, types in names_and_types)


#: The sections of ``ros2 node info``, in its order.
INFO_SECTIONS = ("Subscribers", "Publishers", "Service Servers", "Service Clients",
                 "Action Servers", "Action Clients")


def format_node_info(name: str, sections: Dict[str, NamesAndTypes]) -> str:
    """``ros2 node info NAME``: the name, then each of INFO_SECTIONS as ``  Section:`` and its
    ``    /name: type`` lines (an empty line for an empty section), as print() shows them."""
    lines = [name]
    for section in INFO_SECTIONS:
        lines.append(f"  {section}:")
        lines.append(format_names_and_types(sections.get(section, ())))
    return "\n".join(lines)


def lifecycle_nodes(services_by_node: Dict[str, NamesAndTypes]) -> List[str]:
    """The lifecycle nodes, sorted: those offering ``<node>/get_state`` of type
    lifecycle_msgs/srv/GetState (ros2lifecycle.api._has_lifecycle)."""
    return sorted(node for node, services in services_by_node.items()
                  if any(name == f"{node}/get_state" and GET_STATE_TYPE in types
                         for name, types in services))


def format_state(label: str, state_id: int, node: Optional[str] = None) -> str:
    """``ros2 lifecycle get [NODE]``: ``active [3]``; with the node's name when ros2cli lists
    every node (``/maglev/driver: active [3]``)."""
    return (f"{node}: " if node else "") + f"{label} [{state_id}]"


def format_transitions(transitions: Iterable[TransitionInfo]) -> str:
    """``ros2 lifecycle list NODE``: ``- label [id]``, ``\\tStart: ...``, ``\\tGoal: ...``."""
    return "\n".join(f"- {t.label} [{t.id}]\n\tStart: {t.start}\n\tGoal: {t.goal}"
                     for t in transitions)


def find_transition(requested: str, available: Sequence[TransitionInfo]
                    ) -> Optional[TransitionInfo]:
    """The transition ``ros2 lifecycle set`` picks: by label, else by id (None if neither)."""
    for t in available:
        if t.label == requested:
            return t
    for t in available:
        if str(t.id) == requested:
            return t
    return None


def format_unknown_transition(available: Sequence[TransitionInfo]) -> str:
    """ros2cli's refusal of a transition not available now, on one line."""
    return ("Unknown transition requested, available ones are: "
            + (", ".join(f"{t.label} [{t.id}]" for t in available) or "none"))


def format_node_not_found(node: str, existing: Iterable[str]) -> str:
    return f"Node not found: {node}; nodes: {', '.join(sorted(set(existing))) or 'none'}"


def format_not_lifecycle(node: str, lifecycle: Iterable[str]) -> str:
    return (f"{node} is not a lifecycle node (it offers no {node}/get_state of type "
            f"{GET_STATE_TYPE}); lifecycle nodes: {', '.join(sorted(lifecycle)) or 'none'}")


# --- the graph, through rclpy's public API ---------------------------------------------------

class NodeGraph:
    """Node-graph queries on a ``process.Client``'s node (rclpy initialised)."""

    def __init__(self, client, stack_nodes: Sequence[str] = ()):
        self.client = client
        self.node = client.node
        #: the stack's nodes (fully qualified): the verbs wait for them before deciding
        self.stack_nodes = tuple(stack_nodes)

    def names(self, include_hidden: bool = False) -> List[str]:
        """Fully qualified names of the nodes in the graph (a shared name once per node)."""
        return [full_name(n, ns) for n, ns in self.node.get_node_names_and_namespaces()
                if include_hidden or (n and not n.startswith(HIDDEN_PREFIX))]

    def _split(self, node: str) -> Tuple[str, str]:
        ns, name = node.rsplit("/", 1)
        return name, ns or "/"

    def _by_node(self, query, node: str, include_hidden: bool) -> List[Tuple[str, List[str]]]:
        try:
            got = query(*self._split(node))
        except RuntimeError:  # rclpy's NodeNameNonExistentError: the node left the graph
            return []
        return sorted((n, list(t)) for n, t in got if include_hidden or not is_hidden(n))

    def services(self, node: str, include_hidden: bool = True):
        return self._by_node(self.node.get_service_names_and_types_by_node, node,
                             include_hidden)

    def sections(self, node: str, include_hidden: bool = False) -> Dict[str, NamesAndTypes]:
        """What ``ros2 node info`` shows of ``node``, by section."""
        from rclpy import action

        n = self.node
        return {
            "Subscribers": self._by_node(n.get_subscriber_names_and_types_by_node, node,
                                         include_hidden),
            "Publishers": self._by_node(n.get_publisher_names_and_types_by_node, node,
                                        include_hidden),
            "Service Servers": self._by_node(n.get_service_names_and_types_by_node, node,
                                             include_hidden),
            "Service Clients": self._by_node(n.get_client_names_and_types_by_node, node,
                                             include_hidden),
            "Action Servers": self._by_node(
                lambda name, ns: action.get_action_server_names_and_types_by_node(n, name, ns),
                node, include_hidden),
            "Action Clients": self._by_node(
                lambda name, ns: action.get_action_client_names_and_types_by_node(n, name, ns),
                node, include_hidden),
        }

    def wait(self, target: Optional[str], timeout_s: float) -> bool:
        """Spin until ``target`` is in the graph (True); or, for no target or one that is not
        a node of the stack, until the stack's nodes are and the node set has not changed for
        QUIET_S; at most ``timeout_s``. Whether ``target`` (if any) is in the graph."""
        deadline = time.monotonic() + timeout_s
        last, changed = None, time.monotonic()
        while True:
            now = time.monotonic()
            names = set(self.names(include_hidden=True))
            if names != last:
                last, changed = names, now
            if target is not None and target in names:
                return True
            settled = (set(self.stack_nodes) <= names and now - changed >= QUIET_S
                       and target not in self.stack_nodes)
            if settled or now > deadline:
                return target is None or target in names
            self.client.executor.spin_once(timeout_sec=0.05)

    def settle(self, snapshot: Callable[[], object], timeout_s: float,
               quiet_s: float = ENDPOINTS_QUIET_S,
               done: Callable[[object], bool] = lambda _s: False) -> object:
        """Spin until ``snapshot()`` has not changed for ``quiet_s``, or ``done(snapshot())``,
        at most ``timeout_s``; the last snapshot."""
        deadline = time.monotonic() + timeout_s
        last, changed = snapshot(), time.monotonic()
        while not done(last):
            now = time.monotonic()
            if now - changed >= quiet_s or now > deadline:
                break
            self.client.executor.spin_once(timeout_sec=0.05)
            got = snapshot()
            if got != last:
                last, changed = got, time.monotonic()
        return last

    def find(self, node: str, timeout_s: float) -> str:
        """``node`` once it is in the graph; VerbError naming the nodes there if it is not."""
        if not self.wait(node, timeout_s):
            raise VerbError(format_node_not_found(node, self.names()))
        return node

    def lifecycle_node(self, node: str, timeout_s: float) -> str:
        """``node`` once it is in the graph and offers its get_state service; VerbError if it
        is not there, or is no lifecycle node."""
        self.find(node, timeout_s)
        services = self.settle(lambda: self.services(node), timeout_s,
                               done=lambda s: bool(lifecycle_nodes({node: s})))
        if not lifecycle_nodes({node: services}):
            raise VerbError(format_not_lifecycle(node, self.lifecycle_nodes(timeout_s)))
        return node

    def lifecycle_nodes(self, timeout_s: float, include_hidden: bool = False) -> List[str]:
        """The lifecycle nodes in the graph, once their services stopped changing."""
        self.wait(None, timeout_s)
        by_node = self.settle(
            lambda: {n: self.services(n) for n in self.names(include_hidden)}, timeout_s,
            quiet_s=QUIET_S)
        return lifecycle_nodes(by_node)


# --- lifecycle_msgs calls --------------------------------------------------------------------

def describe_transitions(descriptions) -> List[TransitionInfo]:
    """lifecycle_msgs/msg/TransitionDescription messages as TransitionInfo."""
    return [TransitionInfo(d.transition.label, d.transition.id, d.start_state.label,
                           d.goal_state.label) for d in descriptions]


def get_state(client, node: str, timeout_s: float) -> Tuple[str, int]:
    from lifecycle_msgs.srv import GetState
    state = client.call(GetState, f"{node}/get_state", GetState.Request(),
                        timeout_s).current_state
    return state.label, state.id


def transitions(client, node: str, timeout_s: float, every: bool = False
                ) -> List[TransitionInfo]:
    """The transitions available in ``node``'s current state (``every``: its whole graph)."""
    from lifecycle_msgs.srv import GetAvailableTransitions
    service = "get_transition_graph" if every else "get_available_transitions"
    res = client.call(GetAvailableTransitions, f"{node}/{service}",
                      GetAvailableTransitions.Request(), timeout_s)
    return describe_transitions(res.available_transitions)


def change_state(client, node: str, transition: TransitionInfo, timeout_s: float) -> bool:
    from lifecycle_msgs.srv import ChangeState
    req = ChangeState.Request()
    req.transition.id = transition.id
    req.transition.label = transition.label
    return bool(client.call(ChangeState, f"{node}/change_state", req, timeout_s).success)


# --- the session and the handlers ------------------------------------------------------------

def _check_recorded_stack() -> None:
    """VerbError if the stack ``maglev up`` recorded is gone (as the other verbs say it)."""
    from maglev_tools import process

    gone = process.gone_stack()
    if gone:
        raise VerbError(gone)


@contextlib.contextmanager
def _session(namespace: Optional[str]):
    """A NodeGraph on a hidden client node in the stack's domain (the user's, or a running
    ``maglev up``'s), localhost discovery; shut down afterwards."""
    from maglev_tools import process

    if namespace is None:
        _check_recorded_stack()
    process.apply_ros_environment()
    info = process.running_stack()
    ns = "/" + (namespace or (info["namespace"] if info else "/maglev")).strip("/")
    import rclpy
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    client = process.Client(name=CLIENT_NAME, namespace=ns)
    try:
        yield NodeGraph(client, [resolve(n, client.namespace) for _, n in process.NODES])
    except TimeoutError as err:
        raise VerbError(f"{err} (is the stack running? `maglev up`)") from None
    finally:
        client.close()
        rclpy.try_shutdown()


def _run(args: argparse.Namespace, body: Callable[[NodeGraph], int]) -> int:
    """``body(graph)``'s exit code; a VerbError printed as ``maglev VERB: reason``, exit 1."""
    try:
        with _session(args.namespace) as graph:
            return body(graph)
    except VerbError as err:
        print(f"maglev {getattr(args, 'command', None) or 'lifecycle'}: {err}", file=sys.stderr)
        return 1


def _out(text: str) -> None:
    if text:
        print(text, flush=True)


def _cmd_lifecycle(args: argparse.Namespace) -> int:
    def body(g: NodeGraph) -> int:
        t = args.timeout
        if args.verb == "nodes":
            names = g.lifecycle_nodes(t, include_hidden=args.all)
            if args.count_nodes:
                print(len(names), flush=True)
            else:
                _out("\n".join(names))
            return 0
        if args.verb == "get" and args.node is None:
            for node in g.lifecycle_nodes(t):
                label, state_id = get_state(g.client, node, t)
                print(format_state(label, state_id, node), flush=True)
            return 0
        node = g.lifecycle_node(resolve(args.node, g.client.namespace), t)
        if args.verb == "get":
            print(format_state(*get_state(g.client, node, t)), flush=True)
            return 0
        if args.verb == "list":
            _out(format_transitions(transitions(g.client, node, t, every=args.all)))
            return 0
        available = transitions(g.client, node, t)
        chosen = find_transition(args.transition, available)
        if chosen is None:
            raise VerbError(format_unknown_transition(available))
        if not change_state(g.client, node, chosen, t):
            label, state_id = get_state(g.client, node, t)
            raise VerbError(f"Transitioning failed: {node} refused {chosen.label} "
                            f"[{chosen.id}] and is {format_state(label, state_id)} (its log "
                            "says why)")
        print("Transitioning successful", flush=True)
        return 0
    return _run(args, body)


def _cmd_node(args: argparse.Namespace) -> int:
    def body(g: NodeGraph) -> int:
        t = args.timeout
        if args.verb == "list":
            g.wait(None, t)
            names = g.names(include_hidden=args.all)
            if args.count_nodes:
                print(len(names), flush=True)
                return 0
            if has_duplicates(names):
                print(DUPLICATES_WARNING, file=sys.stderr)
            _out(format_node_list(names))
            return 0
        node = g.find(resolve(args.node, g.client.namespace), t)
        count = g.names(include_hidden=True).count(node)
        if count > 1:
            print(NONUNIQUE_WARNING.format(num_nodes=count, node_name=node), file=sys.stderr)
        sections = g.settle(lambda: g.sections(node, args.include_hidden), t)
        print(format_node_info(node, sections), flush=True)
        return 0
    return _run(args, body)


# --- the parsers -----------------------------------------------------------------------------

LIFECYCLE_HELP = ("like `ros2 lifecycle nodes | get [NODE] | set NODE TRANSITION | list NODE "
                  "[-a]`; NODE relative to the namespace (driver)")
NODE_HELP = "like `ros2 node list | info NODE`; NODE relative to the namespace (controller)"
TRANSITIONS = ("configure", "activate", "deactivate", "cleanup", "shutdown")


#: A wait [s]: a finite number > 0
_seconds = arg_types.positive_number("seconds")


def _common(p: argparse.ArgumentParser) -> None:
    from maglev_tools import reach

    reach.add_arguments(p)
    p.add_argument("--namespace", default=None,
                   help="namespace of the stack (default: the running `maglev up`'s, /maglev)")
    p.add_argument("--timeout", type=_seconds, default=DISCOVERY_WAIT_S,
                   help=f"seconds to wait for the node to be discovered ({DISCOVERY_WAIT_S:g})")


def add_lifecycle_parser(sub) -> argparse.ArgumentParser:
    """``maglev lifecycle ...`` on the ``maglev`` command's subparsers ``sub``."""
    lc = sub.add_parser("lifecycle", help=LIFECYCLE_HELP)
    lcsub = lc.add_subparsers(dest="verb", metavar="VERB")
    lcsub.required = True
    nodes = lcsub.add_parser("nodes", help="the lifecycle nodes (those with a get_state service)")
    nodes.add_argument("-a", "--all", action="store_true", help="hidden nodes too")
    nodes.add_argument("-c", "--count-nodes", action="store_true",
                       help="only the number of lifecycle nodes")
    get = lcsub.add_parser("get", help="the state of NODE (`active [3]`), or of every "
                                       "lifecycle node")
    get.add_argument("node", nargs="?", metavar="NODE")
    st = lcsub.add_parser("set", help="trigger a transition of NODE: configure, activate, "
                                      "deactivate, cleanup, shutdown (or its id)")
    st.add_argument("node", metavar="NODE")
    st.add_argument("transition", metavar="TRANSITION", help=" | ".join(TRANSITIONS))
    ls = lcsub.add_parser("list", help="the transitions available to NODE now")
    ls.add_argument("node", metavar="NODE")
    ls.add_argument("-a", "--all", action="store_true", help="every transition of its graph")
    for p in (nodes, get, st, ls):
        _common(p)
        p.set_defaults(func=_cmd_lifecycle)
    return lc


def add_node_parser(sub) -> argparse.ArgumentParser:
    """``maglev node ...`` on the ``maglev`` command's subparsers ``sub``."""
    np_ = sub.add_parser("node", help=NODE_HELP)
    nsub = np_.add_subparsers(dest="verb", metavar="VERB")
    nsub.required = True
    ls = nsub.add_parser("list", help="the nodes in the graph, fully qualified, sorted")
    ls.add_argument("-a", "--all", action="store_true", help="hidden nodes too")
    ls.add_argument("-c", "--count-nodes", action="store_true", help="only the number of nodes")
    info = nsub.add_parser("info", help="the subscribers, publishers, services and actions of "
                                        "NODE")
    info.add_argument("node", metavar="NODE")
    info.add_argument("--include-hidden", action="store_true",
                      help="hidden topics, services and actions too")
    for p in (ls, info):
        _common(p)
        p.set_defaults(func=_cmd_node)
    return np_
