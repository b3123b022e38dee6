"""The options that say where a stack is (maglev_tools.reach): ``--domain-id``, ``--discovery``
and ``--peers`` are the ROS variables ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE and
ROS_STATIC_PEERS; a split or subnet stack needs an explicit domain; lockstep stays on one host.
Refusals name the value and what is allowed, and start nothing."""

import argparse
import re
import subprocess
import sys

import pytest

from maglev_tools import reach

MAGLEV = [sys.executable, "-m", "maglev_tools.cli"]


def _parse(*argv):
    p = argparse.ArgumentParser()
    reach.add_arguments(p)
    return p.parse_args(list(argv))


def test_the_options_set_the_ros_variables():
    env = {}
    reach.apply(_parse("--domain-id", "7", "--discovery", "subnet"), env)
    assert env == {"ROS_DOMAIN_ID": "7", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    env = {}
    reach.apply(_parse("--peers", "10.0.0.2, rig.lab"), env)  # peers imply subnet
    assert env == {"ROS_STATIC_PEERS": "10.0.0.2;rig.lab", "ROS_AUTOMATIC_DISCOVERY_RANGE":
                   "SUBNET"}
    env = {"ROS_DOMAIN_ID": "3", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    reach.apply(_parse(), env)  # no option: the user's variables hold
    assert env == {"ROS_DOMAIN_ID": "3", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}


@pytest.mark.parametrize("argv, match", [
    (("--domain-id", "233"), r"'233' is invalid: allowed an integer in \[0, 232\]"),
    (("--domain-id", "x"), r"'x' is invalid"),
    (("--peers", " , "), "allowed one or more hosts"),
    (("--discovery", "wan"), "invalid choice"),
])
def test_bad_values_are_refused_naming_them(argv, match, capsys):
    with pytest.raises(SystemExit):
        _parse(*argv)
    assert re.search(match, capsys.readouterr().err)


def test_peers_with_localhost_discovery_are_refused():
    env = {}
    with pytest.raises(reach.ReachError, match="--peers needs --discovery subnet"):
        reach.apply(_parse("--discovery", "localhost", "--peers", "10.0.0.2"), env)
    assert env == {}


def test_a_split_or_subnet_stack_needs_an_explicit_domain():
    with pytest.raises(reach.ReachError, match="a split stack .* needs an explicit domain"):
        reach.check_stack_domain(True, {})
    with pytest.raises(reach.ReachError, match="subnet discovery needs an explicit domain"):
        reach.check_stack_domain(False, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    reach.check_stack_domain(False, {})  # the whole stack on localhost: its own domain
    reach.check_stack_domain(True, {"ROS_DOMAIN_ID": "9"})


def test_a_verb_on_subnet_discovery_needs_a_domain_or_a_recorded_stack():
    subnet = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    with pytest.raises(reach.ReachError, match="a verb on subnet discovery"):
        reach.check_verb_domain(False, subnet)
    reach.check_verb_domain(True, subnet)  # this host's `maglev up` recorded it
    reach.check_verb_domain(False, {**subnet, "ROS_DOMAIN_ID": "9"})
    reach.check_verb_domain(False, {})


def _maglev(tmp_path, *argv):
    """The command with no domain of the user's and a TMPDIR of its own: no `maglev up`
    record of another test is found."""
    import os
    env = {k: v for k, v in os.environ.items() if k not in ("ROS_DOMAIN_ID", "XDG_RUNTIME_DIR")}
    return subprocess.run(MAGLEV + list(argv), capture_output=True, text=True, timeout=60,
                          env={**env, "TMPDIR": str(tmp_path)})


@pytest.mark.parametrize("argv, match", [
    (("up", "--nodes", "controller"), "a split stack (--nodes) needs an explicit domain"),
    (("up", "--discovery", "subnet"), "a stack on subnet discovery needs an explicit domain"),
    (("up", "--lockstep", "--nodes", "plant,driver", "--domain-id", "5"),
     "lockstep runs on one host"),
    (("up", "--lockstep", "--discovery", "subnet", "--domain-id", "5"),
     "lockstep runs on one host"),
    (("up", "--nodes", "plant,brain", "--domain-id", "5"),
     "'plant,brain' is invalid: allowed one or more of plant, controller, driver"),
    (("topic", "list", "--discovery", "subnet"), "a verb on subnet discovery"),
    (("scenario", "run", "demo", "--lockstep", "--discovery", "subnet", "--domain-id", "5"),
     "lockstep runs on one host"),
    (("scenario", "run", "demo", "--attach", "--lockstep"), "--attach takes no --lockstep"),
    (("scenario", "run", "demo", "--attach", "--discovery", "subnet"),
     "a verb on subnet discovery"),
])
def test_the_cli_refuses_before_it_starts_anything(argv, match, tmp_path):
    """Exit 2 with the reason; nothing started (it returns at once, no node is spawned)."""
    r = _maglev(tmp_path, *argv)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert match in r.stderr
    assert "maglev up:" not in r.stdout
