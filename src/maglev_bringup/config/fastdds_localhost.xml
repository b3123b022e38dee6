<?xml version="1.0" encoding="UTF-8" ?>
<!--
  maglev's Fast DDS participant profile: discovery and data on the loopback interface only, over
  UDPv4, without the shared-memory transport (what ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST means,
  minus shared memory). maglev_tools.process.ros_environment() points FASTRTPS_DEFAULT_PROFILES_FILE
  here and sets ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT for the processes it starts: with
  LOCALHOST, rmw_fastrtps_cpp installs its own shared-memory + UDP transports and ignores a profile.

  Why: with the shared-memory transport, a new participant on the machine (any `ros2`/`maglev`
  command, a recorder) makes Fast DDS 2.14 block the stack's publishers for ~333 ms (its port
  health check; eProsima/Fast-DDS#6535), which trips the driver's 20 ms watchdog mid-flight.
  Measured on the development machine: 2-6 of 12 `topic list` + `bag record` starts tripped a
  levitating stack with shared memory, 0 of 12 with this profile; the 3-process ring runs as fast
  over loopback UDP (2185-2253 round trips/s against 2114-2140).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>maglev_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <!-- participants per host and domain that unicast discovery reaches (rmw's LOCALHOST: 32) -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <!-- 4 MiB socket buffers (the kernel caps them at net.core.rmem_max / wmem_max): with the
           212 KiB default a recorder's receive buffer overflowed while its process was busy
           (678 datagrams dropped, /proc/net/snmp RcvbufErrors), and a reliable keep-last-10
           writer cannot resend that far back: the bag lost 25-90 ms of the loop -->
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="maglev_localhost" is_default_profile="true">
    <rtps>
      <builtin>
        <!-- Discovery that completes while a busy machine starts the stack: Fast DDS's default
             announces a participant 5 times 100 ms apart, then every 3 s; a node that missed
             its peers' first announcements matched their endpoints up to 3 s later, and the
             real-time loop ran at 50 Hz meanwhile (the plant waiting for answers that did not
             reach it) - with two busy-loop processes beside the stack, a levitation in that
             time tripped the driver. 2 s of initial
             announcements, then one a second, cost a few datagrams. -->
        <discovery_config>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          <initialAnnouncements>
            <count>20</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
        <!-- a unicast metatraffic locator and no multicast one: discovery by the initial peers -->
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
      <userTransports>
        <transport_id>maglev_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
