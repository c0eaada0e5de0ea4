<?xml version="1.0" encoding="UTF-8"?>
<!-- pantilt Fast DDS profile: a 16 MiB shared-memory segment so that 640x480 colour and 1280x720
     images stay on shared memory (with the default 512 KiB segment they fall back to UDP, where
     best-effort frames are lost), plus UDPv4 so that other hosts stay reachable.
     healthy_check_timeout_ms 150 (Fast DDS: 1000): a process opening another's port checks that the
     port's listeners are alive and, until they are seen so, sleeps a third of this between tries with
     its participant's send mutex held; rclpy's publish keeps the GIL meanwhile, so at 1000 a graph's
     start held whole processes (the hardware node's drive loop too) for 333 ms and more.
     docs/latency.md § 18 has the measurements. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>pantilt_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <healthy_check_timeout_ms>150</healthy_check_timeout_ms>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>pantilt_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="pantilt_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>pantilt_shm</transport_id>
          <transport_id>pantilt_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
