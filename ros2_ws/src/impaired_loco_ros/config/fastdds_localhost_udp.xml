<?xml version="1.0" encoding="UTF-8" ?>
<!--
  What ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST does with Fast DDS (rmw_fastrtps: discovery by unicast to
  127.0.0.1 only, for up to 32 participants, no multicast), without the shared-memory transport that rmw_fastrtps
  always adds in that mode. Used with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, so that rmw_fastrtps leaves
  the transports to this profile.

  Why: with the shared-memory transport, a participant that discovers a new one blocks every send of its own for
  about 0.33 s now and then (Fast DDS 2.14; in 4 to 7 of 40 joins here, none without that transport). The sim
  bridge's /low_state stopped that long when a node joined the graph, and the policy node damped the walking robot.
  benchmarks/discovery_stall_bench.py measures it; docs/runtime_sim.md, "A node joining the graph".
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_localhost</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="impaired_loco_localhost_udp" is_default_profile="true">
      <rtps>
        <builtin>
          <!-- A unicast locator: no default multicast one. -->
          <metatrafficUnicastLocatorList>
            <locator/>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>udp_localhost</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
