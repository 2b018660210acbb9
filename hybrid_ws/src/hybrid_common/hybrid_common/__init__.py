"""Shared by the hybrid-loop nodes: topics and field layouts (ROS-free), QoS and parameters."""
