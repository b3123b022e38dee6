"""The stack split across hosts, the hosts being Linux network namespaces (maglev_tools.netns):
the rig (plant and driver) in one, the controller in a second, the engineer's `maglev` verbs in a
third that runs no node, each with its own TMPDIR and HOME. The rig and the controller share a
subnet and find each other by multicast; the engineer's host sits behind a router, which
multicast does not cross, and reaches them by static peers (``--peers``).

What it shows, as the user would do it: ``maglev up --nodes plant,driver --no-activate
--discovery subnet`` and ``maglev up --nodes controller``; the driver activated from the third
host (``maglev lifecycle set``); ``maglev node info``; levitate, a 100 um step of z, a bag
recorded on the third host that holds the step in the plant's true pose; and the controller's
interface counters, which grew by at least the loop's payload: the loop's data crossed the
link, not a shared-memory segment. Needs root (CAP_NET_ADMIN), as CI runs; it fails with the
reason where the system refuses."""

import json
import pathlib
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from maglev_ros import contract
from maglev_tools import netns

pytestmark = [pytest.mark.timeout(300), pytest.mark.xdist_group("multihost")]

MAGLEV = [sys.executable, "-m", "maglev_tools.cli"]
NS = contract.NAMESPACE
STEP_M = 100e-6
#: the machine's br_netfilter switch before any namespace is made (the switch must leave it)
_BRIDGE_NF = pathlib.Path("/proc/sys/net/bridge/bridge-nf-call-iptables")
MACHINE_BRIDGE_NF = _BRIDGE_NF.read_text().strip() if _BRIDGE_NF.exists() else ""
RECORD_S = 60.0  # the recorder's own end if the test's Ctrl-C never comes
AFTER_STEP_S = 1.5  # recorded after the step's call returned


class Hosts:
    """The three hosts and the two ``maglev up`` of the split stack."""

    def __init__(self, lan: netns.Lan, domain: int) -> None:
        self.lan, self.domain = lan, domain
        self.ups = {}
        self.logs = {}

    def net(self, host: str):
        """The network options of a verb on ``host``."""
        if host == "ops":  # behind the router: the others by static peers
            return ["--peers", f"{self.lan.address('rig')},{self.lan.address('ctl')}",
                    "--domain-id", str(self.domain)]
        return ["--discovery", "subnet", "--domain-id", str(self.domain)]

    def up(self, host: str, *options: str) -> None:
        p = subprocess.Popen(self.lan.command(host, MAGLEV + ["up", *options, *self.net(host)]),
                             env=self.lan.env(host), stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
        self.ups[host], self.logs[host] = p, []

    def wait_up(self, host: str) -> str:
        """Read the ``maglev up`` of ``host`` until it is up; its output so far."""
        p, log = self.ups[host], self.logs[host]
        for line in p.stdout:
            log.append(line)
            if "In another shell" in line:
                threading.Thread(target=lambda: log.extend(p.stdout), daemon=True).start()
                return "".join(log)
        raise AssertionError(f"maglev up on {host} ended ({p.wait()}):\n{''.join(log)}")

    def verb(self, *argv: str, timeout_s: float = 90.0) -> subprocess.CompletedProcess:
        """A `maglev` verb on the engineer's host."""
        return subprocess.run(self.lan.command("ops", MAGLEV + list(argv) + self.net("ops")),
                              env=self.lan.env("ops"), capture_output=True, text=True,
                              timeout=timeout_s)

    def stop(self):
        codes = {}
        for host, p in self.ups.items():
            if p.poll() is None:
                p.send_signal(2)
        for host, p in self.ups.items():
            try:
                codes[host] = p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[host] = p.wait()
        return codes


@pytest.fixture(scope="module")
def hosts():
    reason = netns.problem()
    if reason:
        pytest.fail(f"the namespaces cannot be made here: {reason}")
    with netns.Lan(("rig", "ctl", "ops"), routed=("ops",)) as lan:
        h = Hosts(lan, domain=61)
        try:
            h.up("rig", "--nodes", "plant,driver", "--no-activate")
            h.up("ctl", "--nodes", "controller")
            for host in ("rig", "ctl"):
                h.wait_up(host)
            yield h
        finally:
            codes = h.stop()
            print({host: "".join(log)[-3000:] for host, log in h.logs.items()})
            assert codes == {"rig": 0, "ctl": 0}, codes


def test_the_namespaces_are_separate_hosts(hosts):
    """The premise: each host has its own TMPDIR (no `maglev up` record to share), and the
    engineer's host finds nothing without its static peers (multicast does not cross the
    router), so what the other tests find it found over the network."""
    lan = hosts.lan
    assert len({lan.env(h)["TMPDIR"] for h in lan.hosts}) == 3
    r = subprocess.run(lan.command("ops", MAGLEV + ["node", "list", "--timeout", "3",
                                                    "--discovery", "subnet", "--domain-id",
                                                    str(hosts.domain)]),
                       env=lan.env("ops"), capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "", (r.stdout, r.stderr)


def test_the_switch_forwards_as_a_switch_and_the_machine_keeps_its_settings(hosts):
    """Where br_netfilter is loaded, the switch's namespace skips its iptables hooks for
    bridged frames (as a LAN switch would), and the machine's own setting is what it was."""
    path = _BRIDGE_NF
    if not path.exists():
        return  # no br_netfilter: bridged frames never see iptables
    r = subprocess.run(["ip", "netns", "exec", hosts.lan.switch, "cat", str(path)],
                       capture_output=True, text=True, timeout=30)
    assert r.stdout.strip() == "0", (r.stdout, r.stderr, hosts.lan.notes)
    assert path.read_text().strip() == MACHINE_BRIDGE_NF, "the machine's own setting changed"


def test_the_driver_is_activated_from_the_third_host(hosts):
    r = hosts.verb("lifecycle", "get", "driver")
    assert r.returncode == 0 and r.stdout.strip() == "unconfigured [1]", (r.stdout, r.stderr)
    for transition in ("configure", "activate"):
        r = hosts.verb("lifecycle", "set", "driver", transition)
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip() == "Transitioning successful"
    r = hosts.verb("lifecycle", "get", "driver")
    assert r.stdout.strip() == "active [3]", (r.stdout, r.stderr)


def test_node_info_of_the_controller_from_the_third_host(hosts):
    """As ros2cli prints it: the controller's publishers, subscribers and services."""
    r = hosts.verb("node", "info", "controller")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert out.startswith(f"{NS}/controller\n")
    sections = [line.strip() for line in out.splitlines() if line.strip().endswith(":")
                and not line.startswith("    ")]
    assert sections[:4] == ["Subscribers:", "Publishers:", "Service Servers:",
                            "Service Clients:"], sections
    for name in (f"{NS}/{contract.HALL_VOLTAGES}", f"{NS}/{contract.COIL_COMMAND}",
                 f"{NS}/controller/levitate"):
        assert f"    {name}: " in out, name


def _command_and_hall_bytes(path):
    """(commands in the bag, their CDR bytes, the CDR bytes of one Hall message, the plant's
    true z over plant time as (t [s], z [m]))."""
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([path], default_typestore=store) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        n_cmd = cmd_bytes = hall_bytes = 0
        t, z = [], []
        for conn, _, raw in reader.messages(connections=list(by_topic.values())):
            if conn.topic == f"{NS}/{contract.COIL_COMMAND}":
                n_cmd += 1
                cmd_bytes += len(raw)
            elif conn.topic == f"{NS}/{contract.HALL_VOLTAGES}":
                hall_bytes = len(raw)
            elif conn.topic == f"{NS}/{contract.POSE_TRUTH}":
                msg = reader.deserialize(raw, conn.msgtype)
                t.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
                z.append(msg.pose.position.z)
    return n_cmd, cmd_bytes, hall_bytes, (np.array(t), np.array(z))


def test_levitate_step_and_record_across_the_hosts(hosts, tmp_path):
    """Levitate and step z by 100 um from the engineer's host while it records the loop: the
    bag holds the true z at 0 before the step and at 100 um after it (within the loop's
    precision and the step's overshoot), and the controller's link carried at least the
    recorded commands twice (to the driver and to the recorder, each on another host) and one
    Hall sample per command."""
    r = hosts.verb("lifecycle", "get", "driver")
    if r.stdout.strip() != "active [3]":
        for transition in ("configure", "activate"):
            assert hosts.verb("lifecycle", "set", "driver", transition).returncode == 0
    for _ in range(20):  # refused while the controller has no sample yet
        r = hosts.verb("service", "call", "controller/levitate", "std_srvs/srv/Trigger")
        if r.returncode == 0:
            break
    assert r.returncode == 0, (r.stdout, r.stderr)
    out = tmp_path / "across"
    rx0, tx0 = hosts.lan.counters("ctl")
    rec = subprocess.Popen(hosts.lan.command("ops", MAGLEV + [
        "bag", "record", "-o", str(out), "--duration", str(RECORD_S), contract.POSE_TRUTH,
        contract.COIL_COMMAND, contract.HALL_VOLTAGES, *hosts.net("ops")]),
        env=hosts.lan.env("ops"), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    for line in rec.stdout:  # a progress line with messages: it records
        lines.append(line)
        if " msgs " in line and int(line.split(" msgs ")[0].split()[-1]) > 300:
            break
    # the step from the third host (its discovery by static peers takes a while under load),
    # then the recorder stopped by Ctrl-C once the step's response is in the bag
    step = hosts.verb("step", "z", "100um")
    time.sleep(AFTER_STEP_S)
    rec.send_signal(2)
    lines += rec.stdout.readlines()
    assert rec.wait(timeout=60) == 0, "".join(lines)
    assert step.returncode == 0, step.stderr
    rx1, tx1 = hosts.lan.counters("ctl")
    n_cmd, cmd_bytes, hall_bytes, (t, z) = _command_and_hall_bytes(out)
    assert n_cmd > 1000 and len(t) > 1000, "".join(lines)
    k = int(np.argmax(z > STEP_M / 2))  # where the step crossed half way
    assert 0 < k < len(z) - 500, "the bag holds the step with time on both sides"
    before, after = z[:k][t[:k] < t[k] - 0.05], z[t > t[k] + 0.5]
    assert len(before) > 100 and len(after) > 200
    assert np.all(np.abs(before) < 3e-6), np.abs(before).max()
    assert np.all(np.abs(after - STEP_M) < 3e-6), np.abs(after - STEP_M).max()
    assert tx1 - tx0 >= 2 * cmd_bytes, (tx1 - tx0, cmd_bytes)
    assert rx1 - rx0 >= n_cmd * hall_bytes, (rx1 - rx0, n_cmd, hall_bytes)


BACK_TO_ZERO = """\
scenario: from_the_third_host
events:
  - at: 0.2s
    step: {axis: z, value: 0um}
  - after: 0.6s
    end: {}
"""


def test_a_scenario_attached_from_the_third_host_plays_on_the_split_stack(hosts, tmp_path):
    """`scenario run --attach` on the engineer's host, which runs no node: the events reach the
    controller on its host, the bag is recorded on the engineer's, and the stack runs on."""
    f = tmp_path / "back.yaml"
    f.write_text(BACK_TO_ZERO)
    r = hosts.verb("scenario", "run", str(f), "--attach", "-o", str(tmp_path), "--json",
                   timeout_s=120.0)
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads(r.stdout)
    assert all(e["applied_s"] is not None for e in report["events"]), report["events"]
    _, _, _, (t, z) = _command_and_hall_bytes(pathlib.Path(report["bag"]))
    assert len(z) > 300 and np.all(np.abs(z[t > t[-1] - 0.2]) < 3e-6), np.abs(z[-200:]).max()
    assert all(p.poll() is None for p in hosts.ups.values()), "the stack runs on"
