<?xml version="1.0" encoding="UTF-8"?>
<!-- Copyright 2026 curved_deposition contributors; SPDX-License-Identifier: Apache-2.0
     A 2 s participant lease (Fast DDS default: 20 s): peers drop a killed process after about
     2 s. Used through FASTRTPS_DEFAULT_PROFILES_FILE by test_ros_load.py. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="short_lease" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>2</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
