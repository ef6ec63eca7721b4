"""sim_bridge: a simulated autopilot, forest and 2D LiDAR that speak real MAVLink.

Imports nothing from ``companion``: the two meet only over MAVLink.
"""
