"""OBSTACLE_DISTANCE / DISTANCE_SENSOR -> obstacle points (local NED) -> distance field."""

from companion.perception.assembler import ScanAssembler
from companion.perception.decode import scan_from_distance_sensor, scan_from_obstacle_distance
from companion.perception.memory import PointMemory
from companion.perception.perception import Perception, PerceptionParams, min_clearance_raw
from companion.perception.points import scan_to_points_ne
from companion.perception.scan import ObstacleScan, ScanRejected

__all__ = [
    "ObstacleScan",
    "Perception",
    "PerceptionParams",
    "PointMemory",
    "ScanAssembler",
    "ScanRejected",
    "min_clearance_raw",
    "scan_from_distance_sensor",
    "scan_from_obstacle_distance",
    "scan_to_points_ne",
]
