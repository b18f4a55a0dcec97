<?xml version="1.0" encoding="UTF-8" ?>
<!--
  auv_etc: all DDS traffic stays on this host. Shared memory, plus UDPv4 bound to 127.0.0.1
  only; no builtin transports (they would open sockets on every interface), discovery by
  unicast to 127.0.0.1. Exported as FASTRTPS_DEFAULT_PROFILES_FILE for every process, with
  ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT (LOCALHOST would add an unrestricted UDP
  transport). maxInitialPeersRange covers more participants than one run starts.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>auv_etc_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>auv_etc_udp_loopback</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="auv_etc_localhost_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>auv_etc_shm</transport_id>
          <transport_id>auv_etc_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
