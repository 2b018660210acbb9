"""
The Fast DDS profile of every run: reliable repair and acknowledgement within milliseconds.

A reliable DataWriter repairs a lost sample when a reader answers its heartbeat with a NACK;
Fast DDS's default heartbeat period is 3 s, so on a link that drops 5 % of the packets a
request-reply exchange falls from about 1 300 to about 1.3 round trips per second
(``scripts/bench_link``).  This profile, the default for every DataWriter and DataReader of
a run, sends heartbeats every 2 ms while samples are unacknowledged and
answers heartbeats and NACKs at once: at 5 % loss about 860 round trips per second, against
1 040 on the clean link with it.  On one host it matters at the end of a run: a node
that exits waits until its last messages are acknowledged, which with the default timers
happens only at the next heartbeat, up to 3 s later, in every run (``scripts/bench_scale``: a
short lockstep run 4.4 s without the profile, 1.5 s with it).  The ROS QoS of each topic
(reliability, durability, history) still comes from ``hybrid_common.ros``; the profile sets
only the protocol's timers.

The participants announce themselves every 10 ms for their first half second (Fast DDS's
default: every 100 ms, five times, then every 3 s), so a run's processes find each other
within a few announcements whatever the order they start in: a reused sweep point
started its loop 130-700 ms after its request with the default and 130-210 ms with it
(``scripts/bench_scale``; a point on fresh processes pays the interpreter's start besides).
"""

import os

__all__ = ['PROFILE_ENV', 'write_profile', 'FAST_REPAIR']

#: the environment variable Fast DDS reads its XML profiles from
PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: heartbeat period of the profile (nanoseconds)
HEARTBEAT_NS = 2_000_000

FAST_REPAIR = f"""<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="hybrid_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>50</count>
            <period><sec>0</sec><nanosec>10000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="hybrid_fast_repair_writer" is_default_profile="true">
    <times>
      <initialHeartbeatDelay><sec>0</sec><nanosec>1000000</nanosec></initialHeartbeatDelay>
      <heartbeatPeriod><sec>0</sec><nanosec>{HEARTBEAT_NS}</nanosec></heartbeatPeriod>
      <nackResponseDelay><sec>0</sec><nanosec>0</nanosec></nackResponseDelay>
    </times>
  </data_writer>
  <data_reader profile_name="hybrid_fast_repair_reader" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>0</nanosec></heartbeatResponseDelay>
    </times>
  </data_reader>
</profiles>
"""


def write_profile(folder):
    """Write the profile into ``folder``; return its path (for :data:`PROFILE_ENV`)."""
    path = os.path.join(folder, 'fastdds_profile.xml')
    with open(path, 'w') as fh:
        fh.write(FAST_REPAIR)
    return path
