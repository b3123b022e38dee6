"""``maglev lifecycle`` and ``maglev node`` on a running lockstep stack (real node processes):
each verb a process of its own, as a user runs it; what it says is checked against the driver's
own lifecycle services and the graph as the test's probe (a separate rclpy participant) sees
it. The stack is the module's lockstep_stack (tests/ros/conftest.py): namespace /maglev, the
driver active."""

import subprocess
import sys

import pytest
from lifecycle_msgs.msg import State, Transition

NS = "/maglev"
STACK = {f"{NS}/plant", f"{NS}/controller", f"{NS}/driver"}


MAGLEV = [sys.executable, "-m", "maglev_tools.cli"]  # `maglev`


def maglev(*argv):
    return subprocess.run(MAGLEV + list(argv), capture_output=True, text=True, timeout=60)


def _visible(names_and_types):
    """Names not hidden (no part starts with "_"), as ros2 node info shows them."""
    return {(n, tuple(t)) for n, t in names_and_types
            if not any(p.startswith("_") for p in n.split("/"))}


def _sections(text):
    """``node info`` output as {section: {(name, (types...))}}."""
    out, section = {}, None
    for line in text.splitlines()[1:]:
        if line.startswith("  ") and not line.startswith("    ") and line.endswith(":"):
            section = line.strip()[:-1]
            out[section] = set()
        elif line.startswith("    "):
            name, types = line.strip().split(": ", 1)
            out[section].add((name, tuple(types.split(", "))))
    return out


@pytest.fixture(scope="module")
def probe(lockstep_stack):
    _, probe = lockstep_stack
    return probe


def test_lifecycle_get_shows_the_drivers_state(probe):
    r = maglev("lifecycle", "get", "driver")
    assert r.returncode == 0, r.stderr
    assert probe.client.lifecycle_state("driver") == "active"
    assert r.stdout == f"active [{State.PRIMARY_STATE_ACTIVE}]\n"


def test_lifecycle_set_deactivates_and_activates_the_driver(probe):
    try:
        r = maglev("lifecycle", "set", "driver", "deactivate")
        assert (r.returncode, r.stdout) == (0, "Transitioning successful\n"), r.stderr
        assert probe.client.lifecycle_state("driver") == "inactive"
        r = maglev("lifecycle", "set", f"{NS}/driver", "activate")  # fully qualified too
        assert (r.returncode, r.stdout) == (0, "Transitioning successful\n"), r.stderr
        assert probe.client.lifecycle_state("driver") == "active"
    finally:
        probe.client.activate_driver()  # the module's stack as it was, whatever happened


def test_a_transition_not_available_now_exits_1_naming_the_available_ones(probe):
    r = maglev("lifecycle", "set", "driver", "configure")  # the driver is active
    assert r.returncode == 1
    assert r.stdout == ""
    # from active: deactivate and shutdown (lifecycle_msgs' ids)
    assert r.stderr == ("maglev lifecycle: Unknown transition requested, available ones are: "
                        f"deactivate [{Transition.TRANSITION_DEACTIVATE}], "
                        f"shutdown [{Transition.TRANSITION_ACTIVE_SHUTDOWN}]\n")
    assert probe.client.lifecycle_state("driver") == "active"


def test_lifecycle_list_shows_the_transitions_the_driver_offers_now(probe):
    from lifecycle_msgs.srv import GetAvailableTransitions
    r = maglev("lifecycle", "list", "driver")
    assert r.returncode == 0, r.stderr
    offered = probe.client.call(GetAvailableTransitions, "driver/get_available_transitions",
                                GetAvailableTransitions.Request()).available_transitions
    assert [(t.transition.label, t.transition.id) for t in offered] == [
        ("deactivate", Transition.TRANSITION_DEACTIVATE),
        ("shutdown", Transition.TRANSITION_ACTIVE_SHUTDOWN)]  # from active, by ROS semantics
    lines = r.stdout.splitlines()
    assert lines[0::3] == [f"- {t.transition.label} [{t.transition.id}]" for t in offered]
    assert lines[1::3] == ["\tStart: active"] * len(offered)
    assert lines[2::3] == [f"\tGoal: {t.goal_state.label}" for t in offered]


def test_lifecycle_nodes_lists_exactly_the_driver(probe):
    r = maglev("lifecycle", "nodes")
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"{NS}/driver\n"


def test_node_list_lists_the_stacks_nodes_sorted_and_only_nodes_in_the_graph(probe):
    r = maglev("node", "list")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert STACK <= set(lines)
    assert lines == sorted(lines)
    seen = {f"{ns.rstrip('/')}/{n}" for n, ns in probe.node.get_node_names_and_namespaces()}
    assert set(lines) <= seen  # the others are nodes in the graph (the probe's own, ...)
    assert not [n for n in lines if any(p.startswith("_") for p in n.split("/"))]  # no hidden


def test_node_info_shows_the_controllers_endpoints_as_the_graph_has_them(probe):
    r = maglev("node", "info", "controller")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == f"{NS}/controller"
    got = _sections(r.stdout)
    assert list(got) == ["Subscribers", "Publishers", "Service Servers", "Service Clients",
                         "Action Servers", "Action Clients"]
    n = probe.node
    graph = {
        "Subscribers": _visible(n.get_subscriber_names_and_types_by_node("controller", NS)),
        "Publishers": _visible(n.get_publisher_names_and_types_by_node("controller", NS)),
        "Service Servers": _visible(n.get_service_names_and_types_by_node("controller", NS)),
        "Service Clients": _visible(n.get_client_names_and_types_by_node("controller", NS)),
    }
    for section, expected in graph.items():
        assert got[section] == expected, section
    array, pose = ("std_msgs/msg/Float64MultiArray",), ("geometry_msgs/msg/PoseStamped",)
    assert {(f"{NS}/coil_currents/command", array), (f"{NS}/pose", pose),
            (f"{NS}/axis_efforts", array)} <= got["Publishers"]
    assert {(f"{NS}/hall_voltages", array), (f"{NS}/setpoint", pose),
            ("/diagnostics", ("diagnostic_msgs/msg/DiagnosticArray",))} <= got["Subscribers"]
    trigger = ("std_srvs/srv/Trigger",)
    assert {(f"{NS}/controller/levitate", trigger),
            (f"{NS}/controller/land", trigger)} <= got["Service Servers"]


def test_an_unknown_node_exits_1_naming_the_nodes_that_exist(probe):
    r = maglev("node", "info", "foo")
    assert r.returncode == 1
    assert r.stdout == ""
    assert r.stderr.count("\n") == 1
    prefix = f"maglev node: Node not found: {NS}/foo; nodes: "
    assert r.stderr.startswith(prefix)
    assert STACK <= set(r.stderr[len(prefix):].strip().split(", "))
