"""In-process simulation: world + vehicle + LiDAR + ground-truth record, no sockets.

Time advances only through ``step(dt_s, ...)`` (no wall clock), so flights run as fast as the
CPU allows. All randomness (LiDAR noise and dropout) comes from one seeded generator.
On a collision the record logs it and, with ``stop_on_collision`` (the default), the vehicle
crashes: it stops dead and ignores later setpoints, as a drone that hit a trunk would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.physics.lidar import LidarParams, LidarScan, cast_scan
from sim_bridge.physics.record import FlightRecord
from sim_bridge.physics.vehicle import Vehicle, VehicleParams, VehicleState
from sim_bridge.physics.world import World


@dataclass(frozen=True)
class SimParams:
    """Simulation set-up: component parameters, goal radius, collision and start behaviour."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    lidar: LidarParams = field(default_factory=LidarParams)
    goal_radius_m: float = 0.5
    stop_on_collision: bool = True
    start_in_air: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.vehicle, VehicleParams):
            raise ValueError(f"vehicle must be VehicleParams, got {type(self.vehicle).__name__}")
        if not isinstance(self.lidar, LidarParams):
            raise ValueError(f"lidar must be LidarParams, got {type(self.lidar).__name__}")
        if not (math.isfinite(self.goal_radius_m) and self.goal_radius_m > 0.0):
            raise ValueError(f"goal_radius_m must be finite and > 0, got {self.goal_radius_m}")


class Simulation:
    """One flight in one world.

    The vehicle starts at ``world.start`` (in the air at the start altitude, or on the ground
    below it if ``start_in_air`` is False) facing the goal unless ``yaw_rad`` is given.
    """

    def __init__(
        self,
        world: World,
        params: SimParams | None = None,
        rng: np.random.Generator | None = None,
        yaw_rad: float | None = None,
    ) -> None:
        self.world = world
        self.params = params if params is not None else SimParams()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        if yaw_rad is None:
            d = world.goal[:2] - world.start[:2]
            yaw_rad = math.atan2(d[1], d[0]) if np.any(d) else 0.0
        self.vehicle = Vehicle(
            self.params.vehicle, world.start_ned_m, yaw_rad, in_air=self.params.start_in_air,
            rng=self.rng,
        )
        self.record = FlightRecord(
            world, self.params.vehicle.radius_m, self.params.goal_radius_m
        )
        self.time_s = 0.0
        self._last_state = self.vehicle.state
        self.record.add_event(0.0, "start", f"world={world.name} state={self.vehicle.state.value}")
        self._sample()

    @property
    def collided(self) -> bool:
        return bool(self.record.collisions)

    @property
    def reached_goal(self) -> bool:
        return self.record.reached_goal

    def takeoff(self, alt_m: float | None = None) -> None:
        """Climb to alt_m (default: the world's start altitude)."""
        self.vehicle.takeoff(float(self.world.start[2]) if alt_m is None else alt_m)

    def land(self) -> None:
        self.vehicle.land()

    def step(
        self,
        dt_s: float,
        vel_sp_ned_m_s: np.ndarray | None,
        yaw_rate_sp: float | None = None,
    ) -> None:
        """Advance dt_s with a velocity setpoint (3,) NED (None = brake) and optional yaw rate."""
        self.vehicle.step(dt_s, vel_sp_ned_m_s, yaw_rate_sp)
        self.time_s += dt_s
        clearance_m = self._sample()
        if clearance_m <= 0.0 and self.params.stop_on_collision:
            self.vehicle.crash()
        state = self.vehicle.state
        if state is not self._last_state:
            text = f"{self._last_state.value} -> {state.value}"
            self.record.add_event(self.time_s, "state", text)
            self._last_state = state

    def scan(self) -> LidarScan:
        """A LiDAR scan from the vehicle's current position and yaw."""
        v = self.vehicle
        return cast_scan(
            self.world.cylinders, v.pos_ned_m[:2], v.yaw_rad, self.params.lidar, self.rng
        )

    @property
    def crashed(self) -> bool:
        return self.vehicle.state is VehicleState.CRASHED

    def _sample(self) -> float:
        v = self.vehicle
        return self.record.add_sample(self.time_s, v.pos_ned_m, v.vel_ned_m_s, v.yaw_rad)
