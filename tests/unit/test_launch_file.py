"""maglev_bringup/launch/maglev.launch.py starts what ``maglev up`` starts.

Why the file is not launched here: ``ros2 launch`` needs the ``launch`` and ``launch_ros``
packages, which have no wheels on PyPI (only ROS installs have them), and this suite runs from the
pinned venv without ROS. So the file is read, not run:

- its source (``ast``) names the same packages and executables as ``process.NODES``, the parameter
  file ``process.config_path()`` finds, the lockstep parameters ``process.Stack.args_for`` passes, a
  launch_ros ``LifecycleNode`` for the lifecycle driver and the configure/activate ChangeState
  events;
- its functions run against small stand-ins for the launch classes (they record their arguments),
  so the node actions it would create can be compared with ``maglev up``'s command lines.
  The stand-ins accept any arguments: that the launch_ros API takes these is not checked here.
"""

import ast
import importlib.util
import os
import pathlib
import sys
import types

import pytest
import yaml
from rclpy.lifecycle import LifecycleNode as RclpyLifecycleNode

from maglev_tools import process
from maglev_control import controller_node
from maglev_driver import driver_node
from maglev_sim import plant_node

LAUNCH_FILE = (pathlib.Path(__file__).resolve().parents[2] / "src" / "maglev_bringup" / "launch"
               / "maglev.launch.py")


@pytest.fixture(scope="module")
def tree():
    return ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))


def _constant(tree, name):
    for node in tree.body:
        if isinstance(node, ast.Assign) and [t.id for t in node.targets
                                             if isinstance(t, ast.Name)] == [name]:
            return ast.literal_eval(node.value)
    raise AssertionError(f"no module-level {name} = ... in {LAUNCH_FILE.name}")


def _calls(tree, func_name):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and (
        getattr(n.func, "id", None) == func_name or getattr(n.func, "attr", None) == func_name)]


def _kwarg(call, name):
    for kw in call.keywords:
        if kw.arg == name:
            return ast.literal_eval(kw.value)
    raise AssertionError(f"{ast.unparse(call)} has no {name}=")


def _lockstep_overrides(name):
    """{parameter: value} that ``maglev up --lockstep`` adds to node ``name``'s command line."""
    plain = process.Stack(lockstep=False).args_for(name)
    lockstep = process.Stack(lockstep=True).args_for(name)
    assert lockstep[:len(plain)] == plain
    extra = lockstep[len(plain):]
    assert extra[::2] == ["-p"] * (len(extra) // 2)
    overrides = {}
    for rule in extra[1::2]:
        key, value = rule.split(":=", 1)
        overrides[key] = yaml.safe_load(value)  # as rcl reads -p values
    return overrides


# --- the source --------------------------------------------------------------------------------

def test_it_names_the_packages_and_executables_of_maglev_up(tree):
    assert tuple(_constant(tree, "NODES")) == process.NODES


def test_it_names_the_parameter_file_of_maglev_up(tree):
    params_file = _constant(tree, "PARAMS_FILE")
    found = process.config_path()
    assert params_file[-1] == found.name == "maglev.yaml"
    assert tuple(params_file) == ("config", found.name)
    assert found.parent.name == "config"
    shares = [ast.literal_eval(c.args[0]) for c in _calls(tree, "get_package_share_directory")]
    assert shares == ["maglev_bringup"]


def test_its_lockstep_parameters_are_those_of_maglev_up(tree):
    lockstep = _constant(tree, "LOCKSTEP_PARAMETERS")
    assert set(lockstep) == {name for _, name in process.NODES}
    for _, name in process.NODES:
        assert lockstep[name] == _lockstep_overrides(name), name
    assert lockstep["plant"] == {"mode": "lockstep"}


def test_the_driver_is_a_lifecycle_node_that_is_configured_and_activated(tree):
    lifecycle = set(_constant(tree, "LIFECYCLE_NODES"))
    assert lifecycle == {"driver"}
    modules = {"plant": plant_node, "controller": controller_node, "driver": driver_node}
    for name, module in modules.items():  # the node classes agree
        is_lifecycle = any(isinstance(c, type) and issubclass(c, RclpyLifecycleNode)
                           for c in vars(module).values()
                           if getattr(c, "__module__", None) == module.__name__)
        assert is_lifecycle == (name in lifecycle), name
    assert _calls(tree, "LifecycleNode")
    transitions = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
                   and n.attr.startswith("TRANSITION_")}
    assert transitions == {"TRANSITION_CONFIGURE", "TRANSITION_ACTIVATE"}
    assert len(_calls(tree, "ChangeState")) == 2
    on_transition, = _calls(tree, "OnStateTransition")
    # only configuring -> inactive activates: a driver that deactivated itself (watchdog) stays so
    assert _kwarg(on_transition, "start_state") == "configuring"
    assert _kwarg(on_transition, "goal_state") == "inactive"


def test_it_declares_the_namespace_and_lockstep_arguments(tree):
    args = {ast.literal_eval(c.args[0]): _kwarg(c, "default_value")
            for c in _calls(tree, "DeclareLaunchArgument")}
    assert args == {"namespace": "maglev", "lockstep": "false", "one_process": "false",
                    "nodes": "plant,controller,driver", "discovery": ""}


def test_its_container_and_components_are_those_of_maglev_up_one_process(tree):
    from maglev_ros import container

    package, executable = _constant(tree, "CONTAINER")
    ep = process.entry_point(package, executable)  # the console script ros2 run finds
    assert (ep.module, ep.attr) == ("maglev_ros.container", "run")
    components = _constant(tree, "COMPONENTS")
    assert {name: process.entry_point(pkg, name).module for pkg, name in process.NODES} == \
        components
    assert set(components.values()) == set(container.KNOWN)


# --- the actions it creates, against stand-ins for launch / launch_ros -----------------------

class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _stub_module(name, *classes):
    module = types.ModuleType(name)
    for cls in classes:
        setattr(module, cls, type(cls, (_Recorded,), {}))
    return module


class _Config(_Recorded):  # LaunchConfiguration
    def perform(self, context):
        return context[self.args[0]]


@pytest.fixture
def launch_module(monkeypatch):
    share = process.config_path().parent.parent  # what get_package_share_directory would give
    stubs = {
        "launch": _stub_module("launch", "LaunchDescription"),
        "launch.actions": _stub_module("launch.actions", "DeclareLaunchArgument", "EmitEvent",
                                       "LogInfo", "OpaqueFunction", "RegisterEventHandler"),
        "launch.events": types.SimpleNamespace(matches_action=lambda action: ("matches", action)),
        "launch.substitutions": types.SimpleNamespace(LaunchConfiguration=_Config),
        "launch_ros": types.ModuleType("launch_ros"),
        "launch_ros.actions": _stub_module("launch_ros.actions", "LifecycleNode", "Node"),
        "launch_ros.event_handlers": _stub_module("launch_ros.event_handlers",
                                                  "OnStateTransition"),
        "launch_ros.events": types.ModuleType("launch_ros.events"),
        "launch_ros.events.lifecycle": _stub_module("launch_ros.events.lifecycle",
                                                    "ChangeState"),
        "ament_index_python.packages": types.SimpleNamespace(
            get_package_share_directory=lambda pkg: str(share) if pkg == "maglev_bringup"
            else pytest.fail(f"share directory of {pkg} asked for")),
    }
    for name, module in stubs.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("maglev_launch_under_test", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _node_actions(module, **arguments):
    description = module.generate_launch_description()
    entities, = description.args
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities
                if type(e).__name__ == "DeclareLaunchArgument"}
    opaque, = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    return opaque.kwargs["function"]({**declared, **arguments})


def _as_ros_args(node):
    """The command-line ROS arguments launch_ros makes of a Node's namespace and parameters."""
    params_file, *overrides = node.kwargs["parameters"]
    args = ["--params-file", params_file, "-r", f"__ns:={node.kwargs['namespace']}"]
    for override in overrides:
        for key, value in override.items():
            text = ("true" if value else "false") if isinstance(value, bool) else str(value)
            args += ["-p", f"{key}:={text}"]
    return args


@pytest.mark.parametrize("lockstep", [False, True])
@pytest.mark.parametrize("namespace", [None, "other/ns"])
def test_the_nodes_get_the_command_line_of_maglev_up(launch_module, lockstep, namespace):
    arguments = {"lockstep": str(lockstep).lower()}
    if namespace:
        arguments["namespace"] = namespace
    actions = _node_actions(launch_module, **arguments)
    nodes = [a for a in actions if type(a).__name__ in ("Node", "LifecycleNode")]
    assert [(n.kwargs["package"], n.kwargs["executable"]) for n in nodes] == list(process.NODES)
    stack = process.Stack(lockstep=lockstep, namespace=namespace or "maglev")
    for node in nodes:
        name = node.kwargs["executable"]
        assert node.kwargs["name"] == name
        assert _as_ros_args(node) == stack.args_for(name), name
        assert type(node).__name__ == ("LifecycleNode" if name == "driver" else "Node")


def test_the_driver_is_configured_then_activated_after_configuring(launch_module):
    from lifecycle_msgs.msg import Transition

    actions = _node_actions(launch_module)
    driver, = [a for a in actions if type(a).__name__ == "LifecycleNode"]
    kinds = [type(a).__name__ for a in actions]
    i = actions.index(driver)
    assert kinds[i - 1:i + 2] == ["RegisterEventHandler", "LifecycleNode", "EmitEvent"]
    configure = actions[i + 1].kwargs["event"]
    assert configure.kwargs == {"lifecycle_node_matcher": ("matches", driver),
                                "transition_id": Transition.TRANSITION_CONFIGURE}
    handler, = actions[i - 1].args
    assert handler.kwargs["target_lifecycle_node"] is driver
    assert (handler.kwargs["start_state"], handler.kwargs["goal_state"]) == ("configuring",
                                                                            "inactive")
    activate, = [e.kwargs["event"] for e in handler.kwargs["entities"]
                 if type(e).__name__ == "EmitEvent"]
    assert activate.kwargs == {"lifecycle_node_matcher": ("matches", driver),
                               "transition_id": Transition.TRANSITION_ACTIVATE}


@pytest.mark.parametrize("lockstep", [False, True])
def test_one_process_runs_the_container_of_maglev_up_one_process(launch_module, lockstep):
    actions = _node_actions(launch_module, lockstep=str(lockstep).lower(), one_process="true")
    node, = actions  # one process, no lifecycle events: the container activates the driver
    assert type(node).__name__ == "Node"
    assert (node.kwargs["package"], node.kwargs["executable"]) == ("maglev_ros", "container")
    assert "name" not in node.kwargs and "namespace" not in node.kwargs  # each node's own
    stack = process.Stack(lockstep=lockstep, namespace="maglev", one_process=True)
    command = process.container_command([(pkg, name, stack.args_for(name))
                                         for pkg, name in process.NODES])
    assert command[1] == "-c"  # python -c CODE, then the container's arguments
    assert node.kwargs["arguments"] == ["--activate", *command[3:]]


def test_a_lockstep_value_that_is_not_a_bool_is_refused(launch_module):
    with pytest.raises(ValueError, match="lockstep"):
        _node_actions(launch_module, lockstep="maybe")


@pytest.mark.parametrize("discovery", ["LOCALHOST", "SUBNET"])
def test_each_discovery_range_gets_the_profile_of_maglev_up(launch_module, monkeypatch,
                                                             discovery):
    """The shell's range (LOCALHOST or SUBNET) is carried as ``maglev up`` carries it: the same
    variables as process.ros_environment gives the nodes it starts."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", discovery)
    for key in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE",
                "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY", "RMW_IMPLEMENTATION"):
        monkeypatch.delenv(key, raising=False)
    nodes = [a for a in _node_actions(launch_module)
             if type(a).__name__ in ("Node", "LifecycleNode")]
    expected = {k: v for k, v in process.ros_environment(0).items()
                if k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE")}
    lifeline = {"MAGLEV_PARENT_PID": str(os.getpid())}  # the nodes end with the launch
    profile = {"LOCALHOST": "fastdds_localhost.xml", "SUBNET": "fastdds_subnet.xml"}[discovery]
    assert expected["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith(profile)
    assert expected["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"  # rmw applies it
    for node in nodes:
        assert node.kwargs["additional_env"] == {**expected, **lifeline}


def test_discovery_subnet_overrides_the_shells_localhost(launch_module, monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for key in ("FASTRTPS_DEFAULT_PROFILES_FILE", "ROS_STATIC_PEERS"):
        monkeypatch.delenv(key, raising=False)
    for node in _node_actions(launch_module, discovery="subnet"):
        if type(node).__name__ in ("Node", "LifecycleNode"):
            assert node.kwargs["additional_env"]["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith(
                "fastdds_subnet.xml")


def test_nodes_starts_a_subset_and_the_driver_events_only_with_the_driver(launch_module):
    """nodes:=controller is the controller alone (no lifecycle events: there is no driver);
    nodes:=plant,driver the rig, the driver configured and activated as in the full stack."""
    only = _node_actions(launch_module, nodes="controller")
    assert [(type(a).__name__, a.kwargs["executable"]) for a in only] == [("Node", "controller")]
    rig = _node_actions(launch_module, nodes="driver, plant")
    nodes = [a for a in rig if type(a).__name__ in ("Node", "LifecycleNode")]
    assert [n.kwargs["executable"] for n in nodes] == ["plant", "driver"]  # start order
    assert [type(a).__name__ for a in rig].count("EmitEvent") == 1  # configure (+ handler)
    node, = _node_actions(launch_module, nodes="plant,driver", one_process="true")
    assert node.kwargs["arguments"].count("--node") == 2


@pytest.mark.parametrize("arguments, match", [
    ({"nodes": "plant,brain"}, "nodes must be one or more of plant, controller, driver"),
    ({"nodes": ""}, "nodes must be"),
    ({"discovery": "internet"}, "discovery must be localhost or subnet"),
    ({"lockstep": "true", "nodes": "controller"}, "lockstep runs on one host"),
    ({"lockstep": "true", "discovery": "subnet"}, "lockstep runs on one host"),
])
def test_bad_nodes_discovery_and_lockstep_across_hosts_are_refused(launch_module, arguments,
                                                                   match):
    with pytest.raises(ValueError, match=match):
        _node_actions(launch_module, **arguments)


def test_a_one_process_value_that_is_not_a_bool_is_refused(launch_module):
    with pytest.raises(ValueError, match="one_process must be true or false"):
        _node_actions(launch_module, one_process="maybe")
