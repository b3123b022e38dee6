"""Where a stack's nodes are reached: the ROS domain and the discovery range, the same options on
every verb that starts nodes or talks to them.

    --domain-id N                  ROS_DOMAIN_ID (0-232)
    --discovery localhost|subnet   ROS_AUTOMATIC_DISCOVERY_RANGE LOCALHOST | SUBNET
    --peers A[,B...]               ROS_STATIC_PEERS (implies subnet)

The options are the ROS variables: ``apply`` sets them in this process before any node or
client starts, and everything downstream reads them as it would read the user's (the nodes
started inherit them; maglev_bringup.environment carries each range on maglev's Fast DDS
profile for it). Without an option the user's variables hold, else localhost discovery.
"""

from __future__ import annotations

import argparse
import os
from typing import Mapping, MutableMapping, Optional

#: The discovery choices and the ROS_AUTOMATIC_DISCOVERY_RANGE each means
DISCOVERY = {"localhost": "LOCALHOST", "subnet": "SUBNET"}
#: ROS's domain ids that map to valid UDP ports (rmw: 0-232)
DOMAIN_RANGE = (0, 232)


class ReachError(ValueError):
    """Options that cannot reach a stack, with the reason."""


def domain_id(text: str) -> int:
    """argparse type of ``--domain-id``: an integer in DOMAIN_RANGE (the error names it)."""
    lo, hi = DOMAIN_RANGE
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: allowed an integer in "
                                         f"[{lo}, {hi}]")
    return value


def peers(text: str) -> str:
    """argparse type of ``--peers``: comma-separated hosts as ROS_STATIC_PEERS writes them
    (";"); each is checked where the profile is written (an IPv4 address or a resolvable
    name, maglev_bringup.environment.static_peers)."""
    words = [w.strip() for w in text.replace(";", ",").split(",") if w.strip()]
    if not words:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: allowed one or more hosts "
                                         "(IPv4 addresses or names) separated by commas")
    return ";".join(words)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The three options on parser ``p``."""
    g = p.add_argument_group("where the stack is (the ROS environment, see README: Deployment)")
    g.add_argument("--domain-id", type=domain_id, default=None, metavar="N",
                   help="ROS_DOMAIN_ID of the stack (default: $ROS_DOMAIN_ID, else the running "
                        "`maglev up`'s on this host)")
    g.add_argument("--discovery", choices=tuple(DISCOVERY), default=None,
                   help="localhost: this host only (the default); subnet: the local network, "
                        "UDP on every interface")
    g.add_argument("--peers", type=peers, default=None, metavar="HOST[,HOST]",
                   help="static discovery peers where the network carries no multicast "
                        "(implies --discovery subnet)")


def apply(args: argparse.Namespace, env: MutableMapping[str, str] = os.environ) -> None:
    """Set the variables the options of ``args`` name in ``env`` (this process's environment);
    ReachError for --peers with localhost discovery."""
    discovery = getattr(args, "discovery", None)
    given_peers = getattr(args, "peers", None)
    if given_peers is not None:
        if discovery == "localhost":
            raise ReachError("--peers needs --discovery subnet: static peers are hosts of the "
                             "network, not of localhost discovery")
        discovery = "subnet"
        env["ROS_STATIC_PEERS"] = given_peers
    if discovery is not None:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = DISCOVERY[discovery]
    if getattr(args, "domain_id", None) is not None:
        env["ROS_DOMAIN_ID"] = str(args.domain_id)


def over_network(env: Mapping[str, str] = os.environ) -> bool:
    """Whether ``env`` asks for discovery beyond this host (SUBNET, or SYSTEM_DEFAULT as
    maglev's profiles set it is not: that is only how they are carried)."""
    return env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "SUBNET"


def explicit_domain(env: Mapping[str, str] = os.environ) -> Optional[int]:
    """The domain ``env`` names (ROS_DOMAIN_ID), or None."""
    text = env.get("ROS_DOMAIN_ID", "")
    return int(text) if text.strip() else None


DOMAIN_NEEDED = ("needs an explicit domain, the same on every host: --domain-id N or "
                 "ROS_DOMAIN_ID (0-232); the domain `maglev up` derives on its own is found "
                 "only on its host")


def check_stack_domain(split: bool, env: Mapping[str, str] = os.environ) -> None:
    """ReachError if a stack that is split (a subset of the nodes here) or reached over the
    network has no explicit domain."""
    if (split or over_network(env)) and explicit_domain(env) is None:
        what = "a split stack (--nodes)" if split else "a stack on subnet discovery"
        raise ReachError(f"{what} {DOMAIN_NEEDED}")


def check_verb_domain(has_record: bool, env: Mapping[str, str] = os.environ) -> None:
    """ReachError if a verb on subnet discovery has no explicit domain and no ``maglev up``
    of this host recorded one (``has_record``)."""
    if over_network(env) and explicit_domain(env) is None and not has_record:
        raise ReachError(f"a verb on subnet discovery {DOMAIN_NEEDED}")
