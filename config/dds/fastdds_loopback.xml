<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of hems_vibration: every DDS socket bound to 127.0.0.1.

  Use it only together with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT and
  FASTRTPS_DEFAULT_PROFILES_FILE=<this file> (tools/ros_env.sh sets both):
  - with LOCALHOST, rmw_fastrtps replaces the transports below by its own,
    which listen on 0.0.0.0 and on every interface address (the traffic stays
    on loopback, but the process accepts packets from anywhere);
  - with SYSTEM_DEFAULT but no profile, Fast DDS discovers by multicast on
    every interface. Never set one variable without the other.
  Fast DDS 2.x (Jazzy) reads FASTRTPS_DEFAULT_PROFILES_FILE and ignores
  FASTDDS_DEFAULT_PROFILES_FILE (the Fast DDS 3.x name); on a newer distro
  test/test_loopback_sockets.py tells whether this profile still applies.

  Transports: UDP restricted to 127.0.0.1, and shared memory (what same-host
  processes use for data once they have met). No builtin transports, so
  nothing else is opened.

  Discovery is unicast to 127.0.0.1 only. A participant announces itself to
  the metatraffic ports of participant ids 0 .. maxInitialPeersRange-1 of its
  domain; a process whose id lies beyond that range is never found (with the
  default of 4, the sixth process of a graph hears nothing). 64 covers two
  full graphs (about a dozen processes each) plus probes in one domain.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>hems_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <maxInitialPeersRange>64</maxInitialPeersRange>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>hems_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="hems_loopback" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>hems_udp_loopback</transport_id>
        <transport_id>hems_shm</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <!-- discovery (metatraffic) received on loopback only, sent to loopback only -->
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
        <!-- a participant announces itself 20 times at 10 Hz (Fast DDS's default: 5), then every
             3 s: a graph's processes start over a second or two, and one that came up after another's
             five announcements waited for its next one, up to 3 s (bench/graph_realtime.py, composed
             graph, launch to the first floor block: 3.65 s in 3 of 5 runs, 1.8-2.3 s in 5 of 5 with 20) -->
        <discovery_config>
          <initialAnnouncements>
            <count>20</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
        <!-- no multicast group is joined, none is sent to -->
        <avoid_builtin_multicast>true</avoid_builtin_multicast>
      </builtin>
      <!-- user data over UDP (when shared memory cannot be used) on loopback too -->
      <defaultUnicastLocatorList>
        <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
</profiles>
