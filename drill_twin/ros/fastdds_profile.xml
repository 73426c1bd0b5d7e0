<?xml version="1.0" encoding="UTF-8" ?>
<!-- drill_twin's Fast DDS defaults (drill_twin.ros.transport): a reliable writer's periodic
     heartbeat every 50 ms instead of every 3 s, so that a reader that lost a sample is repaired
     within tens of ms instead of delivering nothing after it for up to 3 s. Used only when the
     user has no Fast DDS profile file of their own (FASTDDS_DEFAULT_PROFILES_FILE,
     FASTRTPS_DEFAULT_PROFILES_FILE, or DEFAULT_FASTDDS_PROFILES.xml in the working directory). -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <data_writer profile_name="drill_twin_writer" is_default_profile="true">
      <times>
        <heartbeat_period>
          <sec>0</sec>
          <nanosec>50000000</nanosec>
        </heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
