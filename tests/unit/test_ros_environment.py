"""The isolation environment of the processes maglev starts: its own domain, discovery on this
host only, carried by maglev's loopback-UDP Fast DDS profile instead of the shared-memory
transport (process.localhost_transport)."""

import xml.etree.ElementTree as ET

from maglev_bringup import environment
from maglev_tools import process

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_localhost_discovery_is_carried_by_the_loopback_udp_profile():
    env = process.localhost_transport({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"  # so rmw applies the profile
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(
        environment.config_path(environment.FASTDDS_PROFILE))


def test_the_profile_uses_udp_on_127_0_0_1_only_and_no_builtin_transports():
    root = ET.parse(environment.config_path(environment.FASTDDS_PROFILE)).getroot()
    transports = root.findall("p:transport_descriptors/p:transport_descriptor", NS)
    assert [t.findtext("p:type", namespaces=NS) for t in transports] == ["UDPv4"]
    assert [a.text for a in transports[0].findall("p:interfaceWhiteList/p:address", NS)] == [
        "127.0.0.1"]
    for size in ("sendBufferSize", "receiveBufferSize"):  # a busy recorder must not overflow
        assert int(transports[0].findtext(f"p:{size}", namespaces=NS)) >= 4 * 2**20
    (participant,) = root.findall("p:participant", NS)
    assert participant.get("is_default_profile") == "true"
    rtps = participant.find("p:rtps", NS)
    assert rtps.findtext("p:useBuiltinTransports", namespaces=NS) == "false"
    builtin = rtps.find("p:builtin", NS)
    addresses = [a.text for a in builtin.iter(f"{{{NS['p']}}}address")]
    assert addresses and set(addresses) == {"127.0.0.1"}  # discovery: unicast on loopback
    assert builtin.find("p:metatrafficMulticastLocatorList", NS) is None


def test_a_users_own_profile_range_or_rmw_is_left_alone():
    for env in ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
                {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                 "FASTRTPS_DEFAULT_PROFILES_FILE": "/my/profile.xml"},
                {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                 "FASTDDS_DEFAULT_PROFILES_FILE": "/my/profile.xml"},
                {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                 "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"},
                {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "10.0.0.2"},
                {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_LOCALHOST_ONLY": "1"}):
        assert process.localhost_transport(dict(env)) == env


def test_without_a_readable_profile_localhost_discovery_stays_as_it_was(monkeypatch, tmp_path):
    broken = tmp_path / "fastdds_localhost.xml"
    broken.write_text("<profiles><participant")
    monkeypatch.setattr(environment, "config_path", lambda name="maglev.yaml": broken)
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert process.localhost_transport(dict(env)) == env  # never a fall back to the whole LAN

    def missing(name="maglev.yaml"):
        raise FileNotFoundError(name)
    monkeypatch.setattr(environment, "config_path", missing)
    assert process.localhost_transport(dict(env)) == env


def test_ros_environment_isolates_by_default(monkeypatch):
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE",
                "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION"):
        monkeypatch.delenv(key, raising=False)
    env = process.ros_environment(42)
    assert env["ROS_DOMAIN_ID"] == "42"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("fastdds_localhost.xml")
