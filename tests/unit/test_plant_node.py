"""The plant node refuses start-up parameters it cannot run with, and survives delivered currents
its model refuses (the body goes back on its stops; the node keeps running)."""

import math

import pytest
from rclpy.parameter import Parameter

from maglev_description import ros_interface as ri
from maglev_sim.plant_node import PlantNode


@pytest.mark.parametrize("name, value", [("current_reject_a", math.inf),
                                         ("current_reject_a", -1.0),
                                         ("current_reject_a", math.nan), ("rate_hz", 0.0),
                                         ("answer_timeout_s", -0.1), ("lockstep_stall_s", 0.0)])
def test_a_start_up_parameter_out_of_range_is_refused_naming_it(context, name, value):
    with pytest.raises(ValueError, match=f"{name} = .* is invalid: allowed"):
        PlantNode(context=context, parameter_overrides=[Parameter(name, value=value)])


def test_currents_the_model_refuses_put_the_body_back_instead_of_crashing(context):
    node = PlantNode(context=context, parameter_overrides=[
        Parameter("mode", value="lockstep"), Parameter("current_reject_a", value=1e300)])
    try:
        node.waiting = True  # as if a sample were waiting for its answer
        node.on_currents(ri.ArrayMessage("coil", 14).encode([1e299] * 14))
        node.waiting = True
        assert node.on_currents(ri.ArrayMessage("coil", 14).encode([0.0] * 14))
        assert node.divergences == 1 and node.steps == 2
    finally:
        node.destroy_node()
