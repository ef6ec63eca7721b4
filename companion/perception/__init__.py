"""OBSTACLE_DISTANCE / DISTANCE_SENSOR -> obstacle points (local NED) -> distance field."""
