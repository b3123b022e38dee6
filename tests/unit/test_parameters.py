"""maglev_ros.parameters: a node's table declares, describes and checks its parameters; a bad
value is refused with a message naming it and what is allowed."""

import math

import pytest

from maglev_ros.parameters import READ_ONLY, STARTUP, Parameter, ParameterSpec

SPEC = ParameterSpec([
    Parameter("rate_hz", 1000.0, "the rate", unit="Hz", low=0.0, low_open=True, when=STARTUP),
    Parameter("gain", 1.0, "a gain", unit="A/m", low=0.0, high=10.0),
    Parameter("mode", "a", "the mode", choices=("a", "b")),
    Parameter("count", 3, "a count", low=0, high=99),
    Parameter("flag", True, "a switch"),
    Parameter("names", ["x", "y"], "element names", when=READ_ONLY),
])


@pytest.mark.parametrize("name, value, allowed", [
    ("rate_hz", 0.0, r"\(0, inf\) Hz"), ("rate_hz", -1.0, r"\(0, inf\) Hz"),
    ("rate_hz", math.nan, r"\(0, inf\) Hz"), ("rate_hz", math.inf, r"\(0, inf\) Hz"),
    ("rate_hz", True, r"\(0, inf\) Hz"), ("rate_hz", "1000", r"\(0, inf\) Hz"),
    ("gain", 10.5, r"\[0, 10\] A/m"), ("mode", "c", "one of 'a', 'b'"),
    ("count", 2.0, r"an integer in \[0, 99\]"), ("count", 100, r"an integer in \[0, 99\]"),
    ("count", False, r"an integer in \[0, 99\]"), ("flag", 1, "true or false")])
def test_a_bad_value_is_refused_naming_it_and_what_is_allowed(name, value, allowed):
    with pytest.raises(ValueError, match=rf"^{name} = .* is invalid: allowed {allowed}$"):
        SPEC.value(name, value)


def test_good_values_pass_and_an_int_for_a_float_becomes_a_float():
    assert SPEC.value("rate_hz", 500) == 500.0 and isinstance(SPEC.value("rate_hz", 500), float)
    assert SPEC.value("gain", 10.0) == 10.0 and SPEC.value("count", 0) == 0
    assert SPEC.value("mode", "b") == "b" and SPEC.value("flag", False) is False


def test_descriptors_carry_closed_ranges_the_description_and_when_it_may_change():
    d = SPEC["gain"].descriptor()
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0, 10)
    assert "[A/m]" in d.description and "run time" in d.additional_constraints
    assert not SPEC["rate_hz"].descriptor().floating_point_range  # open: checked by the node
    assert "start-up only" in SPEC["rate_hz"].descriptor().additional_constraints
    i = SPEC["count"].descriptor().integer_range[0]
    assert (i.from_value, i.to_value, i.step) == (0, 99, 1)
    assert SPEC["names"].descriptor().read_only


def test_the_yaml_defaults_leave_out_the_read_only_names():
    assert SPEC.yaml_defaults() == {"rate_hz": 1000.0, "gain": 1.0, "mode": "a", "count": 3,
                                    "flag": True}
    assert SPEC.names(READ_ONLY) == ("names",) and SPEC.names(STARTUP) == ("rate_hz",)


def test_a_table_refuses_a_default_outside_its_own_range_or_a_name_twice():
    with pytest.raises(ValueError, match="gain = 11.0 is invalid"):
        ParameterSpec([Parameter("gain", 11.0, "", low=0.0, high=10.0)])
    with pytest.raises(ValueError, match="listed twice"):
        ParameterSpec([Parameter("a", 1.0, ""), Parameter("a", 2.0, "")])


def test_an_array_parameter_as_rclpy_hands_it_over_is_a_list():
    """rclpy passes a double array's value as array.array('d'): it is the list it stands for."""
    import array
    spec = ParameterSpec([Parameter("force", [0.0, 0.0, 0.0], "a force", unit="N")])
    assert spec.value("force", array.array("d", [0.0, 0.0, -0.098])) == [0.0, 0.0, -0.098]
    with pytest.raises(ValueError, match="allowed a list"):
        spec.value("force", 1.0)
