"""
Shared by the hybrid-loop nodes and tools.

``topics`` (names, field layouts, exit codes, stamps), ``cdr`` (message decoding) and
``progress`` (watchdog reports) import no ROS; ``ros`` holds the rclpy side (QoS, parameters).
"""
