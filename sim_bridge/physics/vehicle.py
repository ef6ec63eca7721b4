"""A multirotor that tracks NED velocity setpoints the way a real one does: late and limited.

Horizontally the setpoint goes through the structure of a multicopter's velocity loop, with
the numbers fitted to real firmware (:mod:`sim_bridge.physics.vehicles`,
docs/vehicle-model.md):

1. a transport delay ``delay_s`` (link, estimator);
2. optional reference shaping (``shape_tau_s`` > 0): the reference velocity approaches the
   setpoint with time constant ``shape_tau_s``, its acceleration limited to
   ``shape_accel_m_s2`` and its jerk to ``shape_jerk_m_s3`` (ArduPilot's position controller
   shapes velocity commands like this; PX4's offboard velocity goes to the controller as is);
3. a PI velocity controller with reference-acceleration feed-forward, its output an
   acceleration demand limited to ``accel_max_m_s2`` (the tilt limit; the integrator stops
   while saturated);
4. the airframe: the acceleration follows the demand with lag ``accel_tau_s`` and linear drag
   ``drag_1_s`` opposes the velocity, so a PI loop with a slow integrator (PX4) creeps toward
   the setpoint and keeps drifting after a stop while its integrator unwinds.

Optionally (``drift_m_s`` > 0) the position also moves with a drift the velocity does not
show: a first-order Gauss-Markov process per horizontal axis (standard deviation
``drift_m_s``, correlation time ``drift_tau_s``). PX4 SIH's estimate behaves so: its
position wanders 0.26 m a second (median) from what its velocity integrates to, and a world
anchored to that estimate (``scp-sim proxy``) sees the vehicle move that way.

The planner's point-mass model ``x[t+1] = x[t] + u[t] dt`` is wrong in the way the paper
describes: the vehicle overshoots turns and cannot stop on the spot. Vertically the velocity
follows a first-order lag ``climb_tau_s``. Ground is at down = 0 (altitude 0). Everything is
driven by ``dt_s`` (integrated in sub-steps of at most ``MAX_SUBSTEP_S``); there is no wall
clock.

States: LANDED (on the ground, motionless) -> takeoff() -> TAKING_OFF (climbs at
``climb_rate_m_s`` to the target altitude, ignoring velocity setpoints) -> FLYING (tracks
setpoints; ``None`` means the autopilot holds by itself, as PX4 Hold / ArduCopter BRAKE do:
its own position control brakes at ``hold_decel_m_s2`` and stays put, whatever the velocity
loop's integrator held) ->
land() -> LANDING (descends at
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
from collections import deque
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

MAX_SUBSTEP_S = 0.01


class VehicleState(StrEnum):
    """Flight phase of the vehicle (see the module docstring)."""

    LANDED = "landed"
    TAKING_OFF = "taking_off"
    FLYING = "flying"
    LANDING = "landing"
    CRASHED = "crashed"


@dataclass(frozen=True)
class VehicleParams:
    """Vehicle response and limits (see module docstring). The defaults are PX4 SITL's SIH
    quadcopter as fitted in docs/vehicle-model.md; ``sim_bridge.physics.vehicles`` holds the
    fitted set of each firmware."""

    delay_s: float = 0.0502
    shape_tau_s: float = 0.0
    shape_accel_m_s2: float = 10.0
    shape_jerk_m_s3: float = 100.0
    vel_p_1_s: float = 1.5548
    vel_i_1_s2: float = 0.3734
    accel_ff: float = 0.0
    accel_tau_s: float = 0.103
    accel_max_m_s2: float = 5.0
    drag_1_s: float = 0.8708
    speed_max_m_s: float = 5.0
    climb_tau_s: float = 0.3
    hold_decel_m_s2: float = 2.0
    drift_m_s: float = 0.0
    drift_tau_s: float = 2.0
    climb_rate_max_m_s: float = 1.5
    yaw_rate_max_rad_s: float = 2.0
    yaw_tau_s: float = 0.3
    yaw_unset: str = "hold"
    radius_m: float = 0.3
    climb_rate_m_s: float = 1.0
    land_rate_m_s: float = 0.7
    alt_tolerance_m: float = 0.05

    _POSITIVE = ("shape_accel_m_s2", "shape_jerk_m_s3", "accel_tau_s", "accel_max_m_s2",
                 "speed_max_m_s", "climb_tau_s", "climb_rate_max_m_s", "yaw_rate_max_rad_s",
                 "yaw_tau_s", "radius_m", "climb_rate_m_s", "land_rate_m_s", "alt_tolerance_m",
                 "vel_p_1_s", "hold_decel_m_s2", "drift_tau_s")
    _NON_NEGATIVE = ("delay_s", "shape_tau_s", "vel_i_1_s2", "accel_ff", "drag_1_s",
                     "drift_m_s")

    def __post_init__(self) -> None:
        for name in self._POSITIVE + self._NON_NEGATIVE:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"{name} must be a number, got {v!r}")
            if not math.isfinite(v) or v < 0.0 or (v == 0.0 and name in self._POSITIVE):
                sign = "> 0" if name in self._POSITIVE else ">= 0"
                raise ValueError(f"{name} must be finite and {sign}, got {v}")
        if self.delay_s > 1.0:
            raise ValueError(f"delay_s must be <= 1 s, got {self.delay_s}")
        if self.yaw_unset not in ("hold", "travel"):
            raise ValueError(f"yaw_unset must be 'hold' or 'travel', got {self.yaw_unset!r}")


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.hypot(v[0], v[1]))
    return v * (limit / n) if n > limit else v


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
        rng: np.random.Generator | None = None,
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
        self._time_s = 0.0
        self._pending: deque[tuple[float, np.ndarray]] = deque()  # delayed horizontal setpoints
        self._sp_ne = np.zeros(2)  # the setpoint the controller sees now (after the delay)
        self._holding = False  # the autopilot holds by itself (setpoint None)
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self.drift_ne_m_s = np.zeros(2)  # position motion the velocity does not show
        self._reset_loop()

    def _reset_loop(self) -> None:
        """Controller and airframe states of the horizontal loop (all (2,), north/east)."""
        self._ref_ne = self.vel_ned_m_s[:2].copy()
        self._ref_acc_ne = np.zeros(2)
        self._integral_ne = np.zeros(2)
        self._acc_ne = np.zeros(2)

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
        if self.state is VehicleState.LANDED:
            self._reset_loop()
        self.state = VehicleState.TAKING_OFF

    def level_off(self) -> None:
        """End a climb where it is (TAKING_OFF -> FLYING): a mode that commands velocity
        took over before the takeoff altitude."""
        if self.state is VehicleState.TAKING_OFF:
            self.state = VehicleState.FLYING

    def land(self) -> None:
        """Start descending to the ground; no effect when landed or crashed."""
        if self.state in (VehicleState.TAKING_OFF, VehicleState.FLYING):
            self.state = VehicleState.LANDING

    def crash(self) -> None:
        """Stop dead and stay stopped (called on a collision)."""
        self.state = VehicleState.CRASHED
        self.vel_ned_m_s = np.zeros(3)
        self.yaw_rate_rad_s = 0.0
        self._reset_loop()

    def step(
        self,
        dt_s: float,
        vel_sp_ned_m_s: np.ndarray | None = None,
        yaw_rate_sp_rad_s: float | None = None,
    ) -> None:
        """Advance dt_s. vel_sp_ned_m_s: (3,) or None (brake); used only when FLYING."""
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
        if self.state in (VehicleState.CRASHED, VehicleState.LANDED):
            self.vel_ned_m_s = np.zeros(3)
            self.yaw_rate_rad_s = 0.0
            self._time_s += dt_s
            return
        v_cmd = self._velocity_command(vel_sp_ned_m_s)  # (3,)
        holding = vel_sp_ned_m_s is None and self.state is VehicleState.FLYING
        if self._holding and not holding:
            self._reset_loop()  # the velocity loop takes over from rest
        self._holding = holding
        if yaw_rate_sp_rad_s is not None and not math.isfinite(yaw_rate_sp_rad_s):
            raise ValueError(f"yaw_rate_sp must be finite, got {yaw_rate_sp_rad_s}")
        self._pending.append((self._time_s, v_cmd[:2].copy()))
        n = max(1, math.ceil(dt_s / MAX_SUBSTEP_S - 1e-9))
        h = dt_s / n
        for _ in range(n):
            self._substep(h, v_cmd[2])
            if self.state in (VehicleState.CRASHED, VehicleState.LANDED):
                break
        self._step_yaw(dt_s, yaw_rate_sp_rad_s)

    def _substep(self, h: float, vz_cmd: float) -> None:
        p = self.params
        self._time_s += h
        while self._pending and self._pending[0][0] <= self._time_s - p.delay_s + 1e-9:
            self._sp_ne = self._pending.popleft()[1]
        v_old = self.vel_ned_m_s.copy()
        v_ne = v_old[:2]
        if self._holding:
            self._hold_substep(h, v_old, vz_cmd)
            return
        if p.shape_tau_s > 0.0:
            want = _clip_norm((self._sp_ne - self._ref_ne) / p.shape_tau_s, p.shape_accel_m_s2)
            self._ref_acc_ne = self._ref_acc_ne + _clip_norm(want - self._ref_acc_ne,
                                                             p.shape_jerk_m_s3 * h)
            self._ref_ne = self._ref_ne + self._ref_acc_ne * h
        else:
            self._ref_ne = self._sp_ne
            self._ref_acc_ne = np.zeros(2)
        err = self._ref_ne - v_ne
        demand = (p.accel_ff * self._ref_acc_ne + p.vel_p_1_s * err
                  + p.vel_i_1_s2 * self._integral_ne)
        limited = _clip_norm(demand, p.accel_max_m_s2)
        if limited is demand:  # not saturated: integrate (conditional anti-windup)
            self._integral_ne = self._integral_ne + err * h
        lag = 1.0 - math.exp(-h / p.accel_tau_s)
        self._acc_ne = self._acc_ne + (limited - self._acc_ne) * lag
        v_new = np.empty(3)
        v_new[:2] = v_ne + (self._acc_ne - p.drag_1_s * v_ne) * h
        v_new[2] = v_old[2] + (vz_cmd - v_old[2]) * (1.0 - math.exp(-h / p.climb_tau_s))
        self.vel_ned_m_s = v_new
        self.pos_ned_m = self.pos_ned_m + 0.5 * (v_old + v_new) * h
        self._drift(h)
        self._update_state()

    def _hold_substep(self, h: float, v_old: np.ndarray, vz_cmd: float) -> None:
        """The autopilot's own hold: brake at hold_decel_m_s2, then stay (horizontal)."""
        p = self.params
        v_new = v_old.copy()
        v_new[:2] = v_old[:2] - _clip_norm(v_old[:2], p.hold_decel_m_s2 * h)
        v_new[2] = v_old[2] + (vz_cmd - v_old[2]) * (1.0 - math.exp(-h / p.climb_tau_s))
        self.vel_ned_m_s = v_new
        self.pos_ned_m = self.pos_ned_m + 0.5 * (v_old + v_new) * h
        self._drift(h)
        self._update_state()

    def _drift(self, h: float) -> None:
        p = self.params
        if p.drift_m_s <= 0.0 or self.state is not VehicleState.FLYING:
            return
        a = math.exp(-h / p.drift_tau_s)
        self.drift_ne_m_s = a * self.drift_ne_m_s + p.drift_m_s * math.sqrt(1 - a * a) * (
            self._rng.standard_normal(2))
        self.pos_ned_m[:2] += self.drift_ne_m_s * h

    def _velocity_command(self, vel_sp_ned_m_s: np.ndarray | None) -> np.ndarray:
        p = self.params
        if self.state is VehicleState.TAKING_OFF:
            # Altitude gain 1 / (4 tau) makes the climb critically damped through the lag.
            err_m = self._target_alt_m - self.alt_m
            vz = -float(np.clip(err_m / (4.0 * p.climb_tau_s), -p.climb_rate_m_s,
                                p.climb_rate_m_s))
            return np.array([0.0, 0.0, vz])
        if self.state is VehicleState.LANDING:
            return np.array([0.0, 0.0, p.land_rate_m_s])
        if vel_sp_ned_m_s is None:
            return np.zeros(3)
        sp = np.asarray(vel_sp_ned_m_s, dtype=float)
        if sp.shape != (3,) or not np.isfinite(sp).all():
            raise ValueError(f"vel_sp_ned_m_s must be 3 finite numbers, got {vel_sp_ned_m_s!r}")
        sp = sp.copy()
        sp[:2] = _clip_norm(sp[:2], p.speed_max_m_s)
        sp[2] = float(np.clip(sp[2], -p.climb_rate_max_m_s, p.climb_rate_max_m_s))
        return sp

    def _step_yaw(self, dt_s: float, yaw_rate_sp_rad_s: float | None) -> None:
        p = self.params
        if yaw_rate_sp_rad_s is not None:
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
            self._reset_loop()
        elif self.state is VehicleState.TAKING_OFF:
            self.pos_ned_m[2] = min(self.pos_ned_m[2], 0.0)
            if (abs(self._target_alt_m - self.alt_m) < p.alt_tolerance_m
                    and abs(self.vel_ned_m_s[2]) < 0.1):
                self.state = VehicleState.FLYING
