<?xml version="1.0" encoding="UTF-8" ?>
<!-- curvefield's Fast DDS profile for tests, examples and CI: every socket on 127.0.0.1.
     Fast DDS by default binds every interface and multicasts discovery; this profile
     replaces the built-in transports with one UDPv4 transport allowed only on loopback,
     and discovers peers by unicast on 127.0.0.1. On a real robot leave
     FASTDDS_DEFAULT_PROFILES_FILE unset (or point it at the robot's own profile). -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="loopback_only" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>udp_loopback</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
