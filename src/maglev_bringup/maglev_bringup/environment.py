"""How the processes of a maglev stack are configured: the installed parameter file and Fast
DDS profile, and the transport that carries LOCALHOST discovery. Used by the ``maglev`` command
(maglev_tools.process) and by the launch file."""

from __future__ import annotations

import pathlib
import sys
from typing import Dict
from xml.etree import ElementTree

#: The Fast DDS participant profile that carries LOCALHOST discovery (config/, see there)
FASTDDS_PROFILE = "fastdds_localhost.xml"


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
            and not env.get("ROS_STATIC_PEERS", "").strip()
            and env.get("ROS_LOCALHOST_ONLY", "") != "1"
            and not env.get("FASTRTPS_DEFAULT_PROFILES_FILE")
            and not env.get("FASTDDS_DEFAULT_PROFILES_FILE")
            and env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp"):
        return env
    try:
        profile = config_path(FASTDDS_PROFILE)
        ElementTree.parse(profile)
    except (OSError, ElementTree.ParseError):
        return env
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    return env
