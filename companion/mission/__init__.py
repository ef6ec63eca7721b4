"""Waypoint missions: the waypoint list, lat/lon -> local NED, and progress along it."""
