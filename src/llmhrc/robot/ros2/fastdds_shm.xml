<?xml version="1.0" encoding="UTF-8" ?>
<!-- llmhrc's Fast DDS profile: shared memory with an 8 MiB segment (a 640x480 RGB frame is 900 KiB), then UDP. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>llmhrc_shm</transport_id>
        <type>SHM</type>
        <segment_size>8388608</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>llmhrc_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="llmhrc_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>llmhrc_shm</transport_id>
          <transport_id>llmhrc_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
