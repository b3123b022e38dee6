"""Hosts on one LAN, made of Linux network namespaces on this machine: the stand-in for a rig, a
controller and an engineer's machine that the split-stack test and ``maglev bench``'s
``multihost`` part use.

Each host is a network namespace with its loopback up and one veth interface ``eth0`` on
10.213.0.<k>/24, plugged into a bridge that lives in a namespace of its own (so nothing is
added to the machine's own interfaces), a route for multicast (224.0.0.0/4) on ``eth0`` (Fast
DDS's discovery group; without a route a multicast send fails), and its own ``TMPDIR`` and
``HOME`` (namespaces share the file system: a verb that found ``maglev up``'s record under
/tmp would pass here and fail between real hosts). Needs CAP_NET_ADMIN (root) and ``ip`` from
iproute2; ``NetnsError`` says why it cannot be built.

    with Lan(("rig", "ctl", "ops")) as lan:
        p = subprocess.Popen(lan.command("rig", ["maglev", "up", ...]), env=lan.env("rig"))
        rx, tx = lan.counters("ctl")
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import subprocess
import tempfile
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

#: The hosts' networks, 10.213.0.0/24 and (behind the router) 10.213.1.0/24: a private range
#: that exists only inside the namespaces
SUBNET_PREFIX = "10.213."
#: The router's address on each subnet (the hosts' gateway)
GATEWAY = 254
#: The socket buffer limit the stack's profiles ask for [bytes] (the kernel caps SO_RCVBUF)
SOCKET_BUFFER_BYTES = 4 * 1024 * 1024


#: br_netfilter's switches (``/proc/sys/net/bridge``) that the switch turns off in its namespace
BRIDGE_NETFILTER = ("bridge-nf-call-iptables", "bridge-nf-call-ip6tables",
                    "bridge-nf-call-arptables")


class NetnsError(RuntimeError):
    """The namespaces cannot be made here, with the reason the system gave."""


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if check and r.returncode != 0:
        raise NetnsError(f"`ip {' '.join(args)}` failed: {r.stderr.strip() or r.returncode}")
    return r


def _exec(ns: str, *argv: str) -> None:
    r = subprocess.run(["ip", "netns", "exec", ns, *argv], capture_output=True, text=True,
                       timeout=30)
    if r.returncode != 0:
        raise NetnsError(f"`{' '.join(argv)}` in {ns} failed: {r.stderr.strip() or r.returncode}")


def problem() -> str:
    """Why network namespaces cannot be made here ('' if they can): no ``ip``, not root."""
    if shutil.which("ip") is None:
        return "`ip` (iproute2) is not installed"
    if os.geteuid() != 0:
        return (f"network namespaces need CAP_NET_ADMIN: run as root (this is uid "
                f"{os.geteuid()})")
    return ""


class Lan:
    """``hosts`` (short names) as network namespaces on one bridge; ``create()`` /
    ``remove()``, or a ``with`` block. Names are ``mlv<pid>_<host>``, so that parallel runs
    never meet; namespaces left by a run that died are removed by the next. The hosts of
    ``routed`` sit on a second subnet (10.213.1.0/24) behind a router (the switch namespace
    forwards between its two bridges): multicast does not cross it, so they find the others by
    static peers, as a machine in an office reaches the rig in a lab."""

    def __init__(self, hosts: Sequence[str], tag: Optional[str] = None,
                 routed: Sequence[str] = ()) -> None:
        if len(set(hosts)) != len(hosts) or not hosts or not set(routed) <= set(hosts):
            raise ValueError(f"hosts {list(hosts)!r} (routed {list(routed)!r}) is invalid: "
                             "allowed distinct names, the routed ones among them")
        self.hosts = tuple(hosts)
        self.routed = frozenset(routed)
        self.tag = tag or f"mlv{os.getpid()}"
        self.switch = f"{self.tag}_sw"
        self.root: Optional[pathlib.Path] = None
        self.notes: List[str] = []  # what could not be set inside (it is said, not fatal)
        self._made: List[str] = []

    def namespace(self, host: str) -> str:
        return f"{self.tag}_{host}"

    def address(self, host: str) -> str:
        """The host's IPv4 address."""
        return f"{self._prefix(host)}{self.hosts.index(host) + 1}"

    def _prefix(self, host: str) -> str:
        return f"{SUBNET_PREFIX}{1 if host in self.routed else 0}."

    def __enter__(self) -> "Lan":
        self.create()
        return self

    def __exit__(self, *exc) -> None:
        self.remove()

    def create(self) -> None:
        reason = problem()
        if reason:
            raise NetnsError(reason)
        remove_stale()
        self.root = pathlib.Path(tempfile.mkdtemp(prefix=f"{self.tag}-hosts-"))
        try:
            self._add(self.switch)
            for seg in range(2):
                br = f"br{seg}"
                _ip("-n", self.switch, "link", "add", "name", br, "type", "bridge",
                    "mcast_snooping", "0")
                _ip("-n", self.switch, "addr", "add", f"{SUBNET_PREFIX}{seg}.{GATEWAY}/24",
                    "dev", br)
                _ip("-n", self.switch, "link", "set", br, "up")
            if self.routed:
                _exec(self.switch, "sysctl", "-q", "-w", "net.ipv4.ip_forward=1")
            self._plain_bridges()
            for k, host in enumerate(self.hosts):
                ns = self.namespace(host)
                self._add(ns)
                port = f"p{k}"
                _ip("-n", self.switch, "link", "add", "name", port, "type", "veth", "peer",
                    "name", "eth0", "netns", ns)
                _ip("-n", self.switch, "link", "set", port, "master",
                    "br1" if host in self.routed else "br0")
                _ip("-n", self.switch, "link", "set", port, "up")
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("-n", ns, "addr", "add", f"{self.address(host)}/24", "dev", "eth0")
                _ip("-n", ns, "link", "set", "eth0", "up")
                _ip("-n", ns, "route", "add", "default", "via", f"{self._prefix(host)}{GATEWAY}")
                _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", "eth0")
                self._socket_buffers(ns)
                for d in ("tmp", "home"):
                    (self.root / host / d).mkdir(parents=True)
        except BaseException:
            self.remove()
            raise

    def _add(self, ns: str) -> None:
        _ip("netns", "add", ns)
        self._made.append(ns)

    def _plain_bridges(self) -> None:
        """The switch's bridges forward as a switch does: where br_netfilter is loaded, bridged
        frames in the switch's namespace skip its (empty) iptables hooks, per namespace (the
        machine's own setting stays); noted where the kernel refuses."""
        for key in BRIDGE_NETFILTER:
            path = f"/proc/sys/net/bridge/{key}"
            w = subprocess.run(["ip", "netns", "exec", self.switch, "sh", "-c",
                                f"[ ! -e {path} ] || echo 0 > {path}"],
                               capture_output=True, text=True, timeout=30)
            if w.returncode != 0:
                self.notes.append(f"{key} stays on in {self.switch}: {w.stderr.strip()}")

    def _socket_buffers(self, ns: str) -> None:
        """Raise net.core.rmem_max / wmem_max inside ``ns`` to SOCKET_BUFFER_BYTES where they
        are lower and the kernel keeps them per namespace; else noted (the buffers are then
        smaller, which costs only under bursts)."""
        for key in ("rmem_max", "wmem_max"):
            r = subprocess.run(["ip", "netns", "exec", ns, "cat", f"/proc/sys/net/core/{key}"],
                               capture_output=True, text=True, timeout=30)
            value = int(r.stdout.strip()) if r.returncode == 0 and r.stdout.strip() else 0
            if value >= SOCKET_BUFFER_BYTES:
                continue
            w = subprocess.run(["ip", "netns", "exec", ns, "sysctl", "-q", "-w",
                                f"net.core.{key}={SOCKET_BUFFER_BYTES}"],
                               capture_output=True, text=True, timeout=30)
            if w.returncode != 0:
                self.notes.append(f"net.core.{key} stays {value} in {ns}: {w.stderr.strip()}")

    def remove(self) -> None:
        """Delete the namespaces (their interfaces go with them) and the hosts' directories."""
        for ns in reversed(self._made):
            _ip("netns", "del", ns, check=False)
        self._made = []
        if self.root is not None:
            shutil.rmtree(self.root, ignore_errors=True)
            self.root = None

    def env(self, host: str, base: Optional[Mapping[str, str]] = None) -> Dict[str, str]:
        """``base`` (default os.environ) as the host's processes see it: its own TMPDIR and
        HOME, no XDG_RUNTIME_DIR (which would be this machine's)."""
        env = dict(os.environ if base is None else base)
        env.pop("XDG_RUNTIME_DIR", None)
        env["TMPDIR"] = str(self.root / host / "tmp")
        env["HOME"] = str(self.root / host / "home")
        return env

    def command(self, host: str, argv: Sequence[str]) -> List[str]:
        """``argv`` run inside the host's namespace (``ip netns exec`` executes it in place:
        the process is the command's, its pid the one Popen gives)."""
        return ["ip", "netns", "exec", self.namespace(host), *argv]

    def counters(self, host: str) -> Tuple[int, int]:
        """(received, sent) bytes of the host's ``eth0`` so far."""
        r = _ip("-n", self.namespace(host), "-j", "-s", "link", "show", "dev", "eth0")
        stats = json.loads(r.stdout)[0]["stats64"]
        return int(stats["rx"]["bytes"]), int(stats["tx"]["bytes"])


def remove_stale() -> None:
    """Delete the namespaces of runs whose process is gone (``mlv<pid>_...``)."""
    r = _ip("netns", "list", check=False)
    for line in r.stdout.splitlines():
        name = line.split()[0] if line.strip() else ""
        if not name.startswith("mlv") or "_" not in name:
            continue
        pid = name[3:].split("_")[0]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            _ip("netns", "del", name, check=False)
        except OSError:
            pass
