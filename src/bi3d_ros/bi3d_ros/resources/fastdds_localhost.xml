<?xml version="1.0" encoding="UTF-8" ?>
<!--
  bi3d's Fast DDS profile: traffic stays on this machine.
  * Shared memory with 32 MB segments: one Observation (five 256x256 RGB-D views) is
    about 2.3 MB, far past the default 512 KB segment, which made large messages fall
    back to UDP and lose or delay samples.
  * UDPv4 restricted to 127.0.0.1, and no built-in transports, so neither discovery nor
    data leaves loopback. For multi-machine use, point FASTRTPS_DEFAULT_PROFILES_FILE at
    your own profile and set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (see README).
  * A participant lease of 3 s, announced every 1 s: a node that is killed (SIGKILL, OOM)
    sends no goodbye and stays in everyone's ROS graph until its lease runs out, 20 s by
    Fast DDS's default. The nodes and the evaluator watch the graph for the peers an
    episode needs (bi3d.eval.liveness), so this bounds how late they notice one gone.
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
      <builtin>
        <discovery_config>
          <leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
