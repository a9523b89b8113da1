<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of every nbvs_ros process (procs.default_discovery and the
  node executables point FASTRTPS_DEFAULT_PROFILES_FILE here unless a profile file is set).
  A participant that dies without saying goodbye (SIGKILL, a crash, a power cut of its host)
  is dropped by its peers when its lease expires.  Fast DDS's default lease is 20 s: for that
  long a killed learner's last "executing" goal status kept the tip from being withdrawn.
  Here: announce every 1 s, expire after 5 s (4 missed announcements).  The lease seconds
  must equal nbvs_ros.procs.DDS_LEASE_S (tests/test_procs.py checks it).
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="nbvs_ros_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>5</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
