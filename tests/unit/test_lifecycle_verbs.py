"""The pure parts of ``maglev lifecycle`` and ``maglev node`` against ros2cli's output (Jazzy,
ros2cli 0.32: ros2node/verb/info.py, ros2node/verb/list.py, ros2lifecycle/verb/*.py and
ros2lifecycle/api): the expected strings are written from ros2cli's print statements, the
lifecycle ids from lifecycle_msgs' constants."""

import argparse
import io
import contextlib

import pytest
from lifecycle_msgs.msg import State, Transition, TransitionDescription

from maglev_tools import lifecycle_verbs as lv

TALKER = {
    "Subscribers": [],
    "Publishers": [("/parameter_events", ["rcl_interfaces/msg/ParameterEvent"]),
                   ("/rosout", ["rcl_interfaces/msg/Log"]),
                   ("/chatter", ["std_msgs/msg/String"])],
    "Service Servers": [("/talker/get_parameters", ["rcl_interfaces/srv/GetParameters"])],
    "Service Clients": [],
    "Action Servers": [("/talker/fibonacci", ["example_interfaces/action/Fibonacci"])],
    "Action Clients": [],
}


def test_node_info_is_the_name_then_six_sections_with_indented_name_type_lines():
    # ros2 node info: print(name); print('  Subscribers:'); print_names_and_types(...) ...
    # where an empty section prints one empty line (print(*[], sep='\n'))
    expected = ("/talker\n"
                "  Subscribers:\n"
                "\n"
                "  Publishers:\n"
                "    /parameter_events: rcl_interfaces/msg/ParameterEvent\n"
                "    /rosout: rcl_interfaces/msg/Log\n"
                "    /chatter: std_msgs/msg/String\n"
                "  Service Servers:\n"
                "    /talker/get_parameters: rcl_interfaces/srv/GetParameters\n"
                "  Service Clients:\n"
                "\n"
                "  Action Servers:\n"
                "    /talker/fibonacci: example_interfaces/action/Fibonacci\n"
                "  Action Clients:\n"
                "\n")
    assert lv.format_node_info("/talker", TALKER) + "\n" == expected


def _ros2cli_print_names_and_types(names_and_types):
    """ros2node.verb.info.print_names_and_types, verbatim (TopicInfo as (name, types))."""
    print(*[2 * '  ' + s[0] + ': ' + ', '.join(s[1]) for s in names_and_types], sep='\n')


def test_node_info_prints_what_ros2clis_print_statements_print():
    out = io.StringIO()
    with contextlib.redirect_stdout(out):  # ros2node/verb/info.py InfoVerb.main's prints
        print("/talker")
        for section in ("Subscribers", "Publishers", "Service Servers", "Service Clients",
                        "Action Servers", "Action Clients"):
            print(f"  {section}:")
            _ros2cli_print_names_and_types(TALKER[section])
    assert lv.format_node_info("/talker", TALKER) + "\n" == out.getvalue()


def test_a_topic_with_several_types_lists_them_comma_separated():
    text = lv.format_node_info("/n", {"Publishers": [("/t", ["a/msg/A", "b/msg/B"])]})
    assert "    /t: a/msg/A, b/msg/B" in text.splitlines()


def test_node_list_is_sorted_one_per_line_and_empty_without_nodes():
    assert lv.format_node_list(["/maglev/plant", "/maglev/controller", "/maglev/driver"]) == (
        "/maglev/controller\n/maglev/driver\n/maglev/plant")
    assert lv.format_node_list([]) == ""  # ros2 node list prints nothing then


@pytest.mark.parametrize("name, namespace, full", [
    ("talker", "/", "/talker"), ("driver", "/maglev", "/maglev/driver"),
    ("driver", "/maglev/", "/maglev/driver")])
def test_full_names_join_namespace_and_name_as_ros2node_does(name, namespace, full):
    assert lv.full_name(name, namespace) == full


@pytest.mark.parametrize("node, namespace, resolved", [
    ("driver", "/maglev", "/maglev/driver"), ("/maglev/driver", "/other", "/maglev/driver"),
    ("driver", "/", "/driver"), ("a/b", "/ns", "/ns/a/b")])
def test_a_relative_node_is_in_the_stacks_namespace_and_an_absolute_one_stays(
        node, namespace, resolved):
    assert lv.resolve(node, namespace) == resolved


@pytest.mark.parametrize("name, hidden", [
    ("/maglev/pose", False), ("/_maglev_cli_12", True), ("/a/_action/status", True),
    ("/my_node/x", False)])
def test_a_name_is_hidden_when_one_of_its_parts_starts_with_an_underscore(name, hidden):
    assert lv.is_hidden(name) is hidden


def test_lifecycle_nodes_are_those_offering_their_own_get_state_of_the_lifecycle_type():
    services = {
        "/maglev/driver": [("/maglev/driver/change_state", ["lifecycle_msgs/srv/ChangeState"]),
                           ("/maglev/driver/get_state", ["lifecycle_msgs/srv/GetState"])],
        "/maglev/controller": [("/maglev/controller/levitate", ["std_srvs/srv/Trigger"])],
        "/fake": [("/fake/get_state", ["std_srvs/srv/Trigger"])],  # not the lifecycle type
        "/other": [("/maglev/driver/get_state", ["lifecycle_msgs/srv/GetState"])],  # not its own
        "/a/b": [("/a/b/get_state", ["lifecycle_msgs/srv/GetState"])],
    }
    assert lv.lifecycle_nodes(services) == ["/a/b", "/maglev/driver"]


def test_lifecycle_get_prints_label_and_id_with_the_node_only_when_listing_all():
    # ros2 lifecycle get: prefix + f'{state.label} [{state.id}]', prefix f'{node_name}: '
    # when no node was named
    assert lv.format_state("active", State.PRIMARY_STATE_ACTIVE) == "active [3]"
    assert lv.format_state("inactive", State.PRIMARY_STATE_INACTIVE,
                           "/maglev/driver") == "/maglev/driver: inactive [2]"


UNCONFIGURED = [
    lv.TransitionInfo("configure", Transition.TRANSITION_CONFIGURE, "unconfigured",
                      "configuring"),
    lv.TransitionInfo("shutdown", Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, "unconfigured",
                      "shuttingdown"),
]
ACTIVE = [
    lv.TransitionInfo("deactivate", Transition.TRANSITION_DEACTIVATE, "active", "deactivating"),
    lv.TransitionInfo("shutdown", Transition.TRANSITION_ACTIVE_SHUTDOWN, "active",
                      "shuttingdown"),
]


def test_lifecycle_list_prints_each_transition_with_its_start_and_goal_tab_indented():
    # ros2 lifecycle list: f'- {label} [{id}]\n\tStart: {start}\n\tGoal: {goal}' per transition
    assert lv.format_transitions(UNCONFIGURED) == (
        "- configure [1]\n\tStart: unconfigured\n\tGoal: configuring\n"
        "- shutdown [5]\n\tStart: unconfigured\n\tGoal: shuttingdown")
    assert lv.format_transitions([]) == ""


def test_transition_descriptions_become_label_id_start_goal():
    d = TransitionDescription()
    d.transition.id, d.transition.label = Transition.TRANSITION_ACTIVATE, "activate"
    d.start_state.id, d.start_state.label = State.PRIMARY_STATE_INACTIVE, "inactive"
    d.goal_state.id, d.goal_state.label = State.TRANSITION_STATE_ACTIVATING, "activating"
    assert lv.describe_transitions([d]) == [("activate", 3, "inactive", "activating")]


def test_set_picks_the_transition_by_label_else_by_id_else_none():
    assert lv.find_transition("shutdown", ACTIVE) is ACTIVE[1]
    assert lv.find_transition("4", ACTIVE) is ACTIVE[0]
    assert lv.find_transition("configure", ACTIVE) is None  # not available while active
    assert lv.find_transition("activate", ACTIVE) is None


def test_an_unavailable_transition_is_refused_naming_the_available_ones_on_one_line():
    # ros2cli: 'Unknown transition requested, available ones are:' + '\n- {label} [{id}]' each;
    # here on one line, comma separated
    text = lv.format_unknown_transition(ACTIVE)
    assert text == "Unknown transition requested, available ones are: deactivate [4], shutdown [7]"
    assert "\n" not in text


def test_an_unknown_node_is_named_with_the_nodes_that_exist_sorted():
    assert lv.format_node_not_found("/maglev/foo", ["/maglev/plant", "/maglev/controller",
                                                    "/maglev/driver"]) == (
        "Node not found: /maglev/foo; nodes: /maglev/controller, /maglev/driver, /maglev/plant")
    assert lv.format_node_not_found("/x", []) == "Node not found: /x; nodes: none"


def _parser():
    parser = argparse.ArgumentParser(prog="maglev")
    sub = parser.add_subparsers(dest="command")
    lv.add_lifecycle_parser(sub)
    lv.add_node_parser(sub)
    return parser


@pytest.mark.parametrize("argv, fields", [
    (["lifecycle", "nodes"], {"verb": "nodes", "all": False, "count_nodes": False}),
    (["lifecycle", "get"], {"verb": "get", "node": None}),
    (["lifecycle", "get", "driver"], {"verb": "get", "node": "driver"}),
    (["lifecycle", "set", "driver", "deactivate"],
     {"verb": "set", "node": "driver", "transition": "deactivate"}),
    (["lifecycle", "list", "driver", "-a"], {"verb": "list", "node": "driver", "all": True}),
    (["node", "list", "--timeout", "2"], {"verb": "list", "timeout": 2.0, "namespace": None}),
    (["node", "info", "controller", "--namespace", "/rt"],
     {"verb": "info", "node": "controller", "namespace": "/rt", "include_hidden": False}),
])
def test_the_parsers_take_ros2clis_arguments_and_set_a_handler(argv, fields):
    args = _parser().parse_args(argv)
    assert {k: getattr(args, k) for k in fields} == fields
    assert callable(args.func)


@pytest.mark.parametrize("argv", [["lifecycle", "set", "driver"], ["lifecycle"],
                                  ["node", "info"], ["lifecycle", "list"]])
def test_missing_arguments_are_usage_errors(argv):
    with pytest.raises(SystemExit) as err, contextlib.redirect_stderr(io.StringIO()):
        _parser().parse_args(argv)
    assert err.value.code == 2
