"""The isolation environment of the processes maglev starts: its own domain, discovery on this
host only, carried by maglev's loopback-UDP Fast DDS profile instead of the shared-memory
transport (environment.localhost_transport)."""

import xml.etree.ElementTree as ET

from maglev_bringup import environment
from maglev_tools import process

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_localhost_discovery_is_carried_by_the_loopback_udp_profile():
    env = environment.localhost_transport({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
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
        assert environment.localhost_transport(dict(env)) == env


def test_without_a_readable_profile_localhost_discovery_stays_as_it_was(monkeypatch, tmp_path):
    broken = tmp_path / "fastdds_localhost.xml"
    broken.write_text("<profiles><participant")
    monkeypatch.setattr(environment, "config_path", lambda name="maglev.yaml": broken)
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert environment.localhost_transport(dict(env)) == env  # never a fall back to the whole LAN

    def missing(name="maglev.yaml"):
        raise FileNotFoundError(name)
    monkeypatch.setattr(environment, "config_path", missing)
    assert environment.localhost_transport(dict(env)) == env


def test_ros_environment_isolates_by_default(monkeypatch):
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE",
                "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION"):
        monkeypatch.delenv(key, raising=False)
    env = process.ros_environment(42)
    assert env["ROS_DOMAIN_ID"] == "42"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("fastdds_localhost.xml")


# --- SUBNET discovery (a stack across hosts) ---------------------------------------------------

def _content(element):
    """An element's tags and texts, without the layout's whitespace."""
    return [(e.tag, (e.text or "").strip()) for e in element.iter()]


def _transport(root):
    (t,) = root.findall("p:transport_descriptors/p:transport_descriptor", NS)
    return t


def test_the_subnet_profile_is_udp_on_every_interface_without_shared_memory():
    """UDPv4 only, no interface list (every interface of the host), no builtin transports (so no
    shared memory), multicast discovery (no initial peers, no locator lists: Fast DDS's
    defaults), and the localhost profile's socket buffers and announcements."""
    root = ET.parse(environment.config_path(environment.FASTDDS_SUBNET_PROFILE)).getroot()
    local = ET.parse(environment.config_path(environment.FASTDDS_PROFILE)).getroot()
    t = _transport(root)
    assert t.findtext("p:type", namespaces=NS) == "UDPv4"
    assert t.find("p:interfaceWhiteList", NS) is None
    for size in ("sendBufferSize", "receiveBufferSize"):
        assert t.findtext(f"p:{size}", namespaces=NS) == _transport(local).findtext(
            f"p:{size}", namespaces=NS)
    (participant,) = root.findall("p:participant", NS)
    assert participant.get("is_default_profile") == "true"
    rtps = participant.find("p:rtps", NS)
    assert rtps.findtext("p:useBuiltinTransports", namespaces=NS) == "false"
    assert rtps.findtext("p:userTransports/p:transport_id", namespaces=NS) == t.findtext(
        "p:transport_id", namespaces=NS)
    builtin = rtps.find("p:builtin", NS)
    assert list(builtin.iter(f"{{{NS['p']}}}address")) == []
    assert (_content(builtin.find("p:discovery_config", NS)) ==
            _content(local.find("p:participant/p:rtps/p:builtin/p:discovery_config", NS)))


def test_subnet_discovery_is_carried_by_the_subnet_profile(tmp_path):
    env = environment.transport({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, tmp_path)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(
        environment.config_path(environment.FASTDDS_SUBNET_PROFILE))
    assert list(tmp_path.iterdir()) == []  # without peers nothing is written


def test_static_peers_are_written_into_a_copy_of_the_profile(tmp_path):
    """ROS_STATIC_PEERS ("a;b", as ROS writes them; a name resolved) become the
    initialPeersList, beside the multicast group and 127.0.0.1; the copy is otherwise the
    shipped profile, and the same peers give the same file."""
    env = environment.transport({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                                 "ROS_STATIC_PEERS": "10.1.2.3; localhost"}, tmp_path)
    path = env["FASTRTPS_DEFAULT_PROFILES_FILE"]
    assert path.startswith(str(tmp_path))
    root = ET.parse(path).getroot()
    builtin = root.find("p:participant/p:rtps/p:builtin", NS)
    peers = [a.text for a in builtin.findall("p:initialPeersList/p:locator/p:udpv4/p:address",
                                             NS)]
    assert peers == ["239.255.0.1", "127.0.0.1", "10.1.2.3", "127.0.0.1"]
    shipped = ET.parse(environment.config_path(environment.FASTDDS_SUBNET_PROFILE)).getroot()
    assert _content(_transport(root)) == _content(_transport(shipped))
    again = environment.transport({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                                   "ROS_STATIC_PEERS": "10.1.2.3;localhost"}, tmp_path)
    assert again["FASTRTPS_DEFAULT_PROFILES_FILE"] == path
    assert len(list(tmp_path.iterdir())) == 1


def test_a_static_peer_that_is_no_address_is_refused_naming_it(tmp_path):
    import pytest

    for bad in ("10.1.2.300", "no-such-host.invalid"):
        with pytest.raises(ValueError, match=f"static peer '{bad}' is invalid"):
            environment.transport({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                                   "ROS_STATIC_PEERS": bad}, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_a_users_own_subnet_profile_or_rmw_is_left_alone(tmp_path):
    for extra in ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/my/profile.xml"},
                  {"FASTDDS_DEFAULT_PROFILES_FILE": "/my/profile.xml"},
                  {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}, {"ROS_LOCALHOST_ONLY": "1"}):
        env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", **extra}
        assert environment.transport(dict(env), tmp_path) == env
