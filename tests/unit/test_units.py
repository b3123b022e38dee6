"""Command-line quantities: maglev_tools.units."""

import math

import pytest

from maglev_tools import units


@pytest.mark.parametrize("text,kind,si", [
    ("100um", "length", 1e-4), ("0.1mm", "length", 1e-4), ("1e-4", "length", 1e-4),
    ("-50 um", "length", -5e-5), ("1mrad", "angle", 1e-3), ("0.05deg", "angle",
                                                              math.radians(0.05)),
    ("+2urad", "angle", 2e-6), ("500 ms", "time", 0.5), ("1.5s", "time", 1.5),
    ("2", "time", 2.0), ("250us", "time", 2.5e-4), ("2min", "time", 120.0)])
def test_quantities_with_units_become_si(text, kind, si):
    assert units.parse(text, kind) == pytest.approx(si, rel=1e-12)


@pytest.mark.parametrize("text,kind,match", [
    ("100deg", "length", "not a unit of length"), ("1mm", "angle", "not a unit of angle"),
    ("abc", "length", "not a number"), ("1 parsec", "length", "not a unit of length"),
    ("5um", "time", "not a unit of time")])
def test_bad_quantities_are_refused_naming_the_text(text, kind, match):
    with pytest.raises(ValueError, match=match):
        units.parse(text, kind)


def test_axis_kinds():
    assert units.kind_of("z") == "length" and units.kind_of("yaw") == "angle"
    with pytest.raises(ValueError, match="axis"):
        units.kind_of("w")


def test_a_negative_quantity_after_an_option_is_its_value():
    """`--offset -15mm` reaches the option as its value (argparse alone reads "-15mm" as an
    unknown option); a flag followed by an option, and plain tokens, stay as they are."""
    from maglev_tools import cli
    assert cli.join_negative_values(["design", "--offset", "-15mm", "--json"]) == [
        "design", "--offset=-15mm", "--json"]
    assert cli.join_negative_values(["--x", "-.5", "-p", "a:=-1"]) == ["--x=-.5", "-p", "a:=-1"]
    assert cli.join_negative_values(["--json", "--offset=-1mm"]) == ["--json", "--offset=-1mm"]
    assert cli.join_negative_values(["run", "maglev_sim", "plant", "--ros-args", "-5"]) == [
        "run", "maglev_sim", "plant", "--ros-args", "-5"]
    assert cli.join_negative_values(["x", "--", "-1mm"]) == ["x", "--", "-1mm"]


def test_a_negative_positional_value_reaches_its_argument():
    """`maglev step z -50um` and `step --namespace /a yaw -1mrad`: the value parses as the
    positional ``value`` (argparse alone refuses it as an unknown option)."""
    from maglev_tools import cli
    for argv, value in ((["step", "z", "-50um"], "-50um"),
                        (["step", "--namespace", "/a", "yaw", "-1mrad"], "-1mrad"),
                        (["step", "x", "-.5mm"], "-.5mm")):
        args = cli.build_parser().parse_args(cli.join_negative_values(argv))
        assert args.value == value and args.command == "step", argv
    # an option after the value: left to argparse, which names what it cannot read
    assert cli.join_negative_values(["step", "z", "-5um", "--namespace", "/a"]) == [
        "step", "z", "-5um", "--namespace", "/a"]
