<?xml version="1.0" encoding="UTF-8"?>
<!-- pantilt Fast DDS profile: a 16 MiB shared-memory segment so that 640x480 colour and 1280x720
     images stay on shared memory (with the default 512 KiB segment they fall back to UDP, where
     best-effort frames are lost), plus UDPv4 so that other hosts stay reachable. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>pantilt_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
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
