"""The station and a controller as two processes that talk as a ROS 2 robot does.

ROS 2 messages (CDR, by ``rosbags``' typestore) over Zenoh (``eclipse-zenoh``, the
transport of rmw_zenoh), on loopback unless asked; ``mmvs station``, ``mmvs control``,
runs recorded as MCAP (``mmvs run --record``) and replayed (``mmvs replay``).
docs/bridge.md is the guide: the topic map, the watchdogs, the link's faults.
"""

#: The station's default endpoint (7447 is a ROS 2 rmw_zenoh router's).
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7448"
