"""maglev_bringup/config/maglev.yaml mirrors the nodes' defaults, and is found installed or not."""

import yaml

from maglev_tools import process
from maglev_control import controller_node
from maglev_ros import node_main
from maglev_driver import driver_node
from maglev_sim import plant_node

#: every node also declares realtime_priority (node_main.declare_realtime_priority)
RT = {"realtime_priority": node_main.REALTIME_PRIORITY}
NODES = {"plant": {**plant_node.PARAMETER_DEFAULTS, **RT},
         "controller": {**controller_node.PARAMETER_DEFAULTS, **RT},
         "driver": {**driver_node.PARAMETER_DEFAULTS, **RT}}
READ_ONLY = {"plant": set(plant_node.READ_ONLY), "controller": set(),
             "driver": {"coil_names"}}


def test_yaml_values_equal_the_defaults_in_code_for_every_node():
    doc = yaml.safe_load(process.config_path().read_text())
    assert set(doc) == {f"/**/{n}" for n in NODES}
    for node, defaults in NODES.items():
        params = doc[f"/**/{node}"]["ros__parameters"]
        expected = {k: v for k, v in defaults.items() if k not in READ_ONLY[node]}
        assert params == expected, node
        for k, v in params.items():
            assert type(v) is type(expected[k]), (node, k)  # 1000.0 stays a float


def test_the_yaml_has_no_read_only_names_to_override():
    doc = yaml.safe_load(process.config_path().read_text())
    for node, names in READ_ONLY.items():
        assert not names & set(doc[f"/**/{node}"]["ros__parameters"])
