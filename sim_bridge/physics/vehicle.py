"""A multirotor that tracks NED velocity setpoints the way a real one does: late and limited.

The velocity follows the (speed-clamped) setpoint through a first-order lag ``tau_s`` whose
per-step change is capped by ``accel_max_m_s2``, so the planner's point-mass model
``x[t+1] = x[t] + u[t] dt`` is wrong in the way the paper describes: the vehicle overshoots
turns and cannot stop on the spot. Ground is at down = 0 (altitude 0). Everything is driven by
``dt_s``; there is no wall clock.

States: LANDED (on the ground, motionless) -> takeoff() -> TAKING_OFF (climbs at
``climb_rate_m_s`` to the target altitude, ignoring velocity setpoints) -> FLYING (tracks
setpoints; ``None`` means brake to a hover) -> land() -> LANDING (descends at
``land_rate_m_s``) -> LANDED once it touches the ground. A FLYING vehicle that descends onto
the ground is LANDED too. crash() (the simulation calls it on a collision) -> CRASHED: the
vehicle stops dead and ignores everything afterwards.

Yaw: a yaw-rate setpoint (clamped to ``yaw_rate_max_rad_s``) is integrated; without one the
vehicle either holds its heading (``yaw_unset="hold"``, PX4-like) or turns its nose into the
direction of horizontal travel (``yaw_unset="travel"``, ArduPilot-like). Yaw is NED,
wrapped to (-pi, pi].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np


class VehicleState(StrEnum):
    """Flight phase of the vehicle (see the module docstring)."""

    LANDED = "landed"
    TAKING_OFF = "taking_off"
    FLYING = "flying"
    LANDING = "landing"
    CRASHED = "crashed"


@dataclass(frozen=True)
class VehicleParams:
    """Vehicle response and limits (see module docstring)."""

    tau_s: float = 0.3
    accel_max_m_s2: float = 3.0
    speed_max_m_s: float = 5.0
    climb_rate_max_m_s: float = 1.5
    yaw_rate_max_rad_s: float = 2.0
    yaw_tau_s: float = 0.3
    yaw_unset: str = "hold"
    radius_m: float = 0.3
    climb_rate_m_s: float = 1.0
    land_rate_m_s: float = 0.7
    alt_tolerance_m: float = 0.05

    def __post_init__(self) -> None:
        for name in (
            "tau_s", "accel_max_m_s2", "speed_max_m_s", "climb_rate_max_m_s",
            "yaw_rate_max_rad_s", "yaw_tau_s", "radius_m", "climb_rate_m_s",
            "land_rate_m_s", "alt_tolerance_m",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"{name} must be a number, got {v!r}")
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if self.yaw_unset not in ("hold", "travel"):
            raise ValueError(f"yaw_unset must be 'hold' or 'travel', got {self.yaw_unset!r}")


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    a = math.remainder(angle_rad, 2.0 * math.pi)
    return math.pi if a == -math.pi else a


class Vehicle:
    """Point vehicle state and its response to setpoints; see the module docstring."""

    def __init__(
        self,
        params: VehicleParams,
        pos_ned_m: np.ndarray,
        yaw_rad: float = 0.0,
        in_air: bool = True,
    ) -> None:
        pos = np.array(pos_ned_m, dtype=float)
        if pos.shape != (3,) or not np.isfinite(pos).all():
            raise ValueError(f"pos_ned_m must be 3 finite numbers, got {pos_ned_m!r}")
        if not math.isfinite(yaw_rad):
            raise ValueError(f"yaw_rad must be finite, got {yaw_rad}")
        if not in_air:
            pos[2] = 0.0
        elif pos[2] >= 0.0:
            raise ValueError(f"an in-air vehicle needs altitude > 0 (down < 0), got {pos[2]}")
        self.params = params
        self.pos_ned_m = pos
        self.vel_ned_m_s = np.zeros(3)
        self.yaw_rad = wrap_pi(yaw_rad)
        self.yaw_rate_rad_s = 0.0
        self.state = VehicleState.FLYING if in_air else VehicleState.LANDED
        self._target_alt_m = -pos[2]

    @property
    def alt_m(self) -> float:
        """Altitude above the ground, positive up."""
        return -float(self.pos_ned_m[2])

    @property
    def on_ground(self) -> bool:
        return self.state is VehicleState.LANDED

    def takeoff(self, alt_m: float) -> None:
        """Start climbing to alt_m (from the ground or in the air); ValueError if crashed."""
        if not (math.isfinite(alt_m) and alt_m > 0.0):
            raise ValueError(f"takeoff altitude must be finite and > 0, got {alt_m}")
        if self.state is VehicleState.CRASHED:
            raise ValueError("cannot take off: the vehicle has crashed")
        self._target_alt_m = float(alt_m)
        self.state = VehicleState.TAKING_OFF

    def land(self) -> None:
        """Start descending to the ground; no effect when landed or crashed."""
        if self.state in (VehicleState.TAKING_OFF, VehicleState.FLYING):
            self.state = VehicleState.LANDING

    def crash(self) -> None:
        """Stop dead and stay stopped (called on a collision)."""
        self.state = VehicleState.CRASHED
        self.vel_ned_m_s = np.zeros(3)
        self.yaw_rate_rad_s = 0.0

    def step(
        self,
        dt_s: float,
        vel_sp_ned_m_s: np.ndarray | None = None,
        yaw_rate_sp_rad_s: float | None = None,
    ) -> None:
        """Advance dt_s. vel_sp_ned_m_s: (3,) or None (brake to hover); used only when FLYING."""
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
        if self.state in (VehicleState.CRASHED, VehicleState.LANDED):
            self.vel_ned_m_s = np.zeros(3)
            self.yaw_rate_rad_s = 0.0
            return
        p = self.params
        v_cmd = self._velocity_command(vel_sp_ned_m_s)  # (3,)
        dv = (v_cmd - self.vel_ned_m_s) * (1.0 - math.exp(-dt_s / p.tau_s))
        dv_max = p.accel_max_m_s2 * dt_s
        dv_norm = float(np.linalg.norm(dv))
        if dv_norm > dv_max:
            dv *= dv_max / dv_norm
        v_old = self.vel_ned_m_s
        self.vel_ned_m_s = v_old + dv
        self.pos_ned_m = self.pos_ned_m + 0.5 * (v_old + self.vel_ned_m_s) * dt_s
        self._step_yaw(dt_s, yaw_rate_sp_rad_s)
        self._update_state()

    def _velocity_command(self, vel_sp_ned_m_s: np.ndarray | None) -> np.ndarray:
        p = self.params
        if self.state is VehicleState.TAKING_OFF:
            # Altitude gain 1 / (4 tau) makes the climb critically damped through the lag.
            err_m = self._target_alt_m - self.alt_m
            vz = -float(np.clip(err_m / (4.0 * p.tau_s), -p.climb_rate_m_s, p.climb_rate_m_s))
            return np.array([0.0, 0.0, vz])
        if self.state is VehicleState.LANDING:
            return np.array([0.0, 0.0, p.land_rate_m_s])
        if vel_sp_ned_m_s is None:
            return np.zeros(3)
        sp = np.asarray(vel_sp_ned_m_s, dtype=float)
        if sp.shape != (3,) or not np.isfinite(sp).all():
            raise ValueError(f"vel_sp_ned_m_s must be 3 finite numbers, got {vel_sp_ned_m_s!r}")
        sp = sp.copy()
        h = float(np.hypot(sp[0], sp[1]))
        if h > p.speed_max_m_s:
            sp[:2] *= p.speed_max_m_s / h
        sp[2] = float(np.clip(sp[2], -p.climb_rate_max_m_s, p.climb_rate_max_m_s))
        return sp

    def _step_yaw(self, dt_s: float, yaw_rate_sp_rad_s: float | None) -> None:
        p = self.params
        if yaw_rate_sp_rad_s is not None:
            if not math.isfinite(yaw_rate_sp_rad_s):
                raise ValueError(f"yaw_rate_sp must be finite, got {yaw_rate_sp_rad_s}")
            rate = float(np.clip(yaw_rate_sp_rad_s, -p.yaw_rate_max_rad_s, p.yaw_rate_max_rad_s))
        elif p.yaw_unset == "travel" and math.hypot(*self.vel_ned_m_s[:2]) > 0.2:
            heading = math.atan2(self.vel_ned_m_s[1], self.vel_ned_m_s[0])
            err = wrap_pi(heading - self.yaw_rad)
            rate = err * (1.0 - math.exp(-dt_s / p.yaw_tau_s)) / dt_s
            rate = float(np.clip(rate, -p.yaw_rate_max_rad_s, p.yaw_rate_max_rad_s))
        else:
            rate = 0.0
        self.yaw_rate_rad_s = rate
        self.yaw_rad = wrap_pi(self.yaw_rad + rate * dt_s)

    def _update_state(self) -> None:
        p = self.params
        if self.pos_ned_m[2] >= 0.0 and self.state is not VehicleState.TAKING_OFF:
            self.pos_ned_m[2] = 0.0
            self.state = VehicleState.LANDED
            self.vel_ned_m_s = np.zeros(3)
            self.yaw_rate_rad_s = 0.0
        elif self.state is VehicleState.TAKING_OFF:
            self.pos_ned_m[2] = min(self.pos_ned_m[2], 0.0)
            if (abs(self._target_alt_m - self.alt_m) < p.alt_tolerance_m
                    and abs(self.vel_ned_m_s[2]) < 0.1):
                self.state = VehicleState.FLYING
