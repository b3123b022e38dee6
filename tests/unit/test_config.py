"""maglev_bringup/config/maglev.yaml is the nodes' parameter tables' defaults (maglev_ros.parameters:
one table per node), and is found installed or not."""

import yaml

from maglev_control import controller_node
from maglev_driver import driver_node
from maglev_ros.parameters import READ_ONLY
from maglev_sim import plant_node
from maglev_tools import process

SPECS = {"plant": plant_node.SPEC, "controller": controller_node.SPEC, "driver": driver_node.SPEC}


def test_yaml_values_equal_the_defaults_of_each_nodes_table():
    doc = yaml.safe_load(process.config_path().read_text())
    assert set(doc) == {f"/**/{n}" for n in SPECS}
    for node, spec in SPECS.items():
        params = doc[f"/**/{node}"]["ros__parameters"]
        expected = spec.yaml_defaults()
        assert params == expected, node
        assert list(params) == list(expected), node  # in the table's order
        for k, v in params.items():
            assert type(v) is type(expected[k]), (node, k)  # 1000.0 stays a float


def test_the_yaml_has_no_read_only_names_to_override():
    doc = yaml.safe_load(process.config_path().read_text())
    for node, spec in SPECS.items():
        assert not set(spec.names(READ_ONLY)) & set(doc[f"/**/{node}"]["ros__parameters"])


def test_every_default_is_allowed_by_its_own_row():
    for spec in SPECS.values():
        for name, default in spec.defaults().items():
            assert spec.value(name, default) == default
