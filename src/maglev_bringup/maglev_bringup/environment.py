"""How the processes of a maglev stack are configured: the installed parameter file and Fast
DDS profiles, and the transports that carry LOCALHOST and SUBNET discovery. Used by the
``maglev`` command (maglev_tools.process) and by the launch file."""

from __future__ import annotations

import hashlib
import ipaddress
import os
import pathlib
import socket
import sys
from typing import Dict, List, Optional
from xml.etree import ElementTree

#: The Fast DDS participant profile that carries LOCALHOST discovery (config/, see there)
FASTDDS_PROFILE = "fastdds_localhost.xml"
#: The one that carries SUBNET discovery: UDP on every interface, no shared memory
FASTDDS_SUBNET_PROFILE = "fastdds_subnet.xml"
#: Fast DDS's multicast discovery group (its default initial peer; kept beside static peers)
DISCOVERY_MULTICAST = "239.255.0.1"
#: The XML namespace of Fast DDS profiles
PROFILES_NS = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"


def share_path(folder: str, name: str) -> pathlib.Path:
    """maglev_bringup/<folder>/<name>: the installed share directory on a ROS install, else the
    copy beside the package source (editable installs)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        p = pathlib.Path(get_package_share_directory("maglev_bringup")) / folder / name
        if p.is_file():
            return p
    except Exception:  # no ament index in a plain venv
        pass
    for p in (pathlib.Path(sys.prefix) / "share" / "maglev_bringup" / folder / name,
              pathlib.Path(__file__).resolve().parent.parent / folder / name):
        if p.is_file():
            return p
    raise FileNotFoundError(f"maglev_bringup/{folder}/{name} not found")


def config_path(name: str = "maglev.yaml") -> pathlib.Path:
    """maglev_bringup/config/<name> (the parameter file by default)."""
    return share_path("config", name)


def scenario_path(name: str) -> pathlib.Path:
    """maglev_bringup/scenarios/<name>: a scenario shipped with the project."""
    return share_path("scenarios", name)


def runtime_dir() -> pathlib.Path:
    """This user's directory for maglev's run-time files (``maglev up``'s record, written
    profiles): $XDG_RUNTIME_DIR, else $TMPDIR/maglev-<uid> (/tmp by default)."""
    base = os.environ.get("XDG_RUNTIME_DIR") or os.path.join(
        os.environ.get("TMPDIR", "/tmp"), f"maglev-{os.getuid()}")
    return pathlib.Path(base)


def transport(env: Dict[str, str], directory: Optional[pathlib.Path] = None) -> Dict[str, str]:
    """The transport for the discovery range ``env`` asks for: ``localhost_transport`` or
    ``subnet_transport`` (``directory``: where a profile with static peers is written, by
    default ``runtime_dir()``); any other range is left to rmw."""
    range_ = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    if range_ == "SUBNET":
        return subnet_transport(env, directory or runtime_dir())
    return localhost_transport(env)


def _own_profile_allowed(env: Dict[str, str]) -> bool:
    """Whether maglev may give its profile: no profile of the user's, Fast DDS as the RMW,
    and no ROS_LOCALHOST_ONLY=1 (rcl then forces LOCALHOST whatever the range says)."""
    return (env.get("ROS_LOCALHOST_ONLY", "") != "1"
            and not env.get("FASTRTPS_DEFAULT_PROFILES_FILE")
            and not env.get("FASTDDS_DEFAULT_PROFILES_FILE")
            and env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp")


def static_peers(text: str) -> List[str]:
    """The IPv4 addresses of ROS_STATIC_PEERS (peers separated by ";", as ROS writes them;
    a host name is resolved here); ValueError naming a peer that is no IPv4 address and
    resolves to none."""
    peers = []
    for word in (w.strip() for w in text.split(";")):
        if not word:
            continue
        try:
            peers.append(str(ipaddress.IPv4Address(word)))
            continue
        except ValueError:
            pass
        try:
            peers.append(socket.gethostbyname(word))
        except (OSError, UnicodeError):
            raise ValueError(f"static peer {word!r} is invalid: allowed an IPv4 address or a "
                             "host name that resolves to one") from None
    return peers


def subnet_profile(peers: List[str], directory: pathlib.Path) -> pathlib.Path:
    """The SUBNET profile: the shipped one without static peers, else a copy in ``directory``
    whose initialPeersList holds the multicast group, 127.0.0.1 (participants on this host,
    where the network carries no multicast) and ``peers`` (named after its content, so that
    every process with the same peers shares one file)."""
    shipped = config_path(FASTDDS_SUBNET_PROFILE)
    if not peers:
        return shipped
    ElementTree.register_namespace("", PROFILES_NS)
    tree = ElementTree.parse(shipped)
    builtin = tree.getroot().find(f".//{{{PROFILES_NS}}}participant/{{{PROFILES_NS}}}rtps/"
                                  f"{{{PROFILES_NS}}}builtin")
    initial = ElementTree.SubElement(builtin, f"{{{PROFILES_NS}}}initialPeersList")
    for address in [DISCOVERY_MULTICAST, "127.0.0.1", *peers]:
        locator = ElementTree.SubElement(initial, f"{{{PROFILES_NS}}}locator")
        udp = ElementTree.SubElement(locator, f"{{{PROFILES_NS}}}udpv4")
        ElementTree.SubElement(udp, f"{{{PROFILES_NS}}}address").text = address
    text = ElementTree.tostring(tree.getroot(), encoding="unicode")
    path = directory / f"fastdds_subnet_{hashlib.sha256(text.encode()).hexdigest()[:12]}.xml"
    if not path.is_file():
        directory.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text('<?xml version="1.0" encoding="UTF-8" ?>\n' + text + "\n")
        tmp.replace(path)  # whole, also for a process that reads it meanwhile
    return path


def subnet_transport(env: Dict[str, str], directory: pathlib.Path) -> Dict[str, str]:
    """SUBNET discovery carried out by maglev's profile ``config/fastdds_subnet.xml``: UDP on
    every interface, no shared memory (its stalls, see ``localhost_transport``; and the data
    across hosts goes over the network in any case), the static peers of ROS_STATIC_PEERS
    written into it (``subnet_profile``), ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT so that
    rmw applies it. Left alone as ``localhost_transport`` leaves them: a profile of the user's,
    another RMW, ROS_LOCALHOST_ONLY=1. ValueError for a static peer that is invalid."""
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "SUBNET" or not _own_profile_allowed(env):
        return env
    peers = static_peers(env.get("ROS_STATIC_PEERS", ""))
    try:
        profile = subnet_profile(peers, directory)
        ElementTree.parse(profile)
    except (OSError, ElementTree.ParseError):  # rmw's own SUBNET then, as for LOCALHOST
        return env
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    return env


def localhost_transport(env: Dict[str, str]) -> Dict[str, str]:
    """LOCALHOST discovery (the user's, or maglev's default) carried out by maglev's Fast DDS
    profile ``config/fastdds_localhost.xml``: UDP on 127.0.0.1 only, no shared memory, and
    ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT so that rmw_fastrtps_cpp applies the profile
    instead of installing its own transports. The shared-memory transport lets any new
    participant on the machine block the stack's publishers for ~333 ms (eProsima/Fast-DDS#6535;
    measured in the profile's comment). Left alone: another discovery range, static peers
    (ROS_STATIC_PEERS: rmw adds them only under LOCALHOST or SUBNET), ROS_LOCALHOST_ONLY=1 (rcl
    then forces LOCALHOST whatever the range says), a profile of the user's
    (FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE), another RMW, and a
    profile file that is missing or does not parse (Fast DDS would then fall back to its
    defaults, multicast discovery on every interface: LOCALHOST stays as it was)."""
    if not (env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
            and not env.get("ROS_STATIC_PEERS", "").strip() and _own_profile_allowed(env)):
        return env
    try:
        profile = config_path(FASTDDS_PROFILE)
        ElementTree.parse(profile)
    except (OSError, ElementTree.ParseError):
        return env
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    return env
