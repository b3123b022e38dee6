<?xml version="1.0" encoding="UTF-8" ?>
<!--
  maglev's Fast DDS participant profile for a stack across hosts (the subnet discovery of
  `maglev up` and of the launch file's discovery:=subnet): discovery and data over UDPv4 on every interface of the
  host, without the shared-memory transport, as the localhost profile (fastdds_localhost.xml)
  is on the loopback interface alone. maglev_bringup.environment.subnet_transport points
  FASTRTPS_DEFAULT_PROFILES_FILE here and sets ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, so
  that rmw_fastrtps_cpp applies the profile instead of installing its own transports.

  Discovery is Fast DDS's default, multicast on 239.255.0.1 (port 7400 + 250 * domain). Where the
  network carries no multicast, static peers (ROS_STATIC_PEERS, the peers option of
  `maglev`) are written into
  a copy of this file as the initialPeersList, beside the multicast group and 127.0.0.1: under
  SYSTEM_DEFAULT rmw itself ignores ROS_STATIC_PEERS.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>maglev_udp_subnet</transport_id>
      <type>UDPv4</type>
      <!-- participants per host and domain that unicast discovery (static peers) reaches -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <!-- the localhost profile's 4 MiB socket buffers (see there; the kernel caps them at
           net.core.rmem_max / wmem_max) -->
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="maglev_subnet" is_default_profile="true">
    <rtps>
      <builtin>
        <!-- the localhost profile's announcements: 2 s of initial ones, then one a second -->
        <discovery_config>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          <initialAnnouncements>
            <count>20</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
      <userTransports>
        <transport_id>maglev_udp_subnet</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
