<?xml version="1.0" encoding="UTF-8" ?>
<!--
  bi3d's Fast DDS profile: traffic stays on this machine.
  * Shared memory with 32 MB segments: one Observation (five 256x256 RGB-D views) is
    about 2.3 MB, far past the default 512 KB segment, which made large messages fall
    back to UDP and lose or delay samples.
  * UDPv4 restricted to 127.0.0.1, and no built-in transports, so neither discovery nor
    data leaves loopback. For multi-machine use, point FASTRTPS_DEFAULT_PROFILES_FILE at
    your own profile and set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (see README).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>bi3d_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>bi3d_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="bi3d_localhost" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>bi3d_shm</transport_id>
        <transport_id>bi3d_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
