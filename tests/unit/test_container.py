"""maglev_ros.container: the ``--node MODULE [ARGS...]`` groups it runs in one process, and what
it refuses (an unknown module is named and not imported, arguments before the first node, a
node twice, no node); node_main.run_nodes is the one skeleton of a process of one or more
nodes (the plant's tick in a shared thread is tests/unit/test_plant_node.py's)."""

import pytest

from maglev_ros import container, node_main


def test_each_node_keeps_its_own_ros_arguments():
    groups = container.parse([
        "--node", "maglev_sim.plant_node", "--ros-args", "-p", "mode:=lockstep",
        "--node", "maglev_control.controller_node", "--ros-args", "-p", "use_sim_time:=true",
        "-r", "__ns:=/x", "--node", "maglev_driver.driver_node"])
    assert groups == [("maglev_sim.plant_node", ["-p", "mode:=lockstep"]),
                      ("maglev_control.controller_node", ["-p", "use_sim_time:=true",
                                                          "-r", "__ns:=/x"]),
                      ("maglev_driver.driver_node", [])]


@pytest.mark.parametrize("argv, why", [
    (["--node", "os"], "'os' is not a maglev node: allowed maglev_sim.plant_node"),
    (["--node"], "None is not a maglev node"),
    (["-p", "a:=1", "--node", "maglev_sim.plant_node"], "'-p' before the first --node"),
    (["--node", "maglev_sim.plant_node", "--node", "maglev_sim.plant_node"], "given twice"),
    ([], "no --node given"),
])
def test_what_is_not_a_set_of_nodes_is_refused_naming_it(argv, why):
    with pytest.raises(ValueError, match=why):
        container.parse(argv)


def test_main_refuses_with_exit_2_and_starts_nothing(capsys):
    assert container.main(["--node", "subprocess"]) == 2
    assert "'subprocess' is not a maglev node" in capsys.readouterr().err


def test_every_known_module_gives_a_component_of_its_node():
    import importlib
    for module in container.KNOWN:
        component = importlib.import_module(module).COMPONENT
        assert isinstance(component, node_main.Component), module
        assert component.factory.__module__ == module and callable(component.warm)
