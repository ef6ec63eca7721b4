"""Fault injection for the bridge: lossy / late / dropped links and misbehaving sensors.

All times are simulation seconds since start (``--speed`` scales them with everything else).
Windows are ``[at_s, at_s + duration_s)``; a duration of 0 disables the fault.

- ``loss_pct``: each packet, in either direction, is dropped with this probability (percent).
- ``latency_ms``: every outgoing packet is delayed by this much.
- ``lidar_dropout_prob``: a whole OBSTACLE_DISTANCE revolution is not sent with this probability.
- ``odom_freeze_at_s`` / ``odom_freeze_s``: the estimator hangs: LOCAL_POSITION_NED, ODOMETRY,
  ATTITUDE and GLOBAL_POSITION_INT repeat the message captured when the window began
  (same values, same timestamps).
- ``nan_at_s`` / ``nan_s``: odometry messages carry NaN positions and velocities.
- ``link_drop_at_s`` / ``link_drop_s``: nothing goes out and everything coming in is lost.
- ``pos_jump_at_s`` / ``pos_jump_m``: an estimator reset (ArduPilot's EKF reset or lane
  switch, PX4's ``xy_reset_counter``): from ``pos_jump_at_s`` on, the reported north position
  (LOCAL_POSITION_NED.x, ODOMETRY.x) is ``pos_jump_m`` larger than the true one, and ODOMETRY's
  ``reset_counter`` is 1 instead of 0 (PX4 sends it there, from vehicle_odometry's
  reset_counter; ArduPilot's LOCAL_POSITION_NED has no such field and announces nothing). The
  vehicle itself does not move.
- ``gps_loss_at_s`` / ``gps_loss_s``: the GPS stops; the estimate dead-reckons on and the
  odometry keeps coming (PX4's ODOMETRY stream sends whatever vehicle_odometry holds).
  ArduPilot, as ArduCopter 4.7.0-dev SITL did with SIM_GPS1_ENABLE 0 (measured on the
  ground, docs/faults.md row 10): GPS_RAW_INT fix_type 1 and 3 satellites from the start
  (0.5 s after, there), SYS_STATUS's GPS bits unchanged (still present and healthy 14 s
  later), EKF_STATUS_REPORT without POS_HORIZ_REL / ABS and PRED_POS_HORIZ_REL / ABS
  (flags 831 -> 39) from GPS_LOSS_EKF_S on. PX4, from its source (not measured): GPS_RAW_INT
  without a fix and SYS_STATUS's GPS health bit cleared from the start, LOCAL_POSITION_NED
  stopped once the position is invalid, EKF2_NOAID_TOUT (5 s) in
  (streams/LOCAL_POSITION_NED.hpp sends only with xy_valid and v_xy_valid). Neither
  personality's failsafe acts on it (ArduCopter's EKF failsafe changed to LAND 8.1 s in).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ODOMETRY_MESSAGES = frozenset({"LOCAL_POSITION_NED", "ODOMETRY", "ATTITUDE",
                               "GLOBAL_POSITION_INT"})
_NAN_FIELDS = frozenset({"x", "y", "z", "vx", "vy", "vz"})
_SENSOR_GPS = 32  # MAV_SYS_STATUS_SENSOR_GPS
_EKF_HORIZ = 8 | 16 | 256 | 512  # EKF_POS_HORIZ_REL / ABS, EKF_PRED_POS_HORIZ_REL / ABS
_NO_FIX = 1  # GPS_FIX_TYPE_NO_FIX
PX4_NOAID_TIMEOUT_S = 5.0  # EKF2_NOAID_TOUT default: the position invalid this long after
GPS_LOSS_EKF_S = 7.2  # ArduCopter SITL: EKF3 lost its horizontal position this long after


class FaultConfigError(ValueError):
    """A fault file or flag is wrong; the message names the file and key."""


@dataclass(frozen=True)
class FaultParams:
    """Which faults to inject and when (see the module docstring)."""

    loss_pct: float = 0.0
    latency_ms: float = 0.0
    lidar_dropout_prob: float = 0.0
    odom_freeze_at_s: float = 0.0
    odom_freeze_s: float = 0.0
    nan_at_s: float = 0.0
    nan_s: float = 0.0
    link_drop_at_s: float = 0.0
    link_drop_s: float = 0.0
    pos_jump_at_s: float = 0.0
    pos_jump_m: float = 0.0
    gps_loss_at_s: float = 0.0
    gps_loss_s: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{f.name} must be a finite number, got {v!r}")
            if v < 0:
                raise ValueError(f"{f.name} must be >= 0, got {v}")
        if self.loss_pct > 100.0:
            raise ValueError(f"loss_pct must be in [0, 100], got {self.loss_pct}")
        if self.lidar_dropout_prob > 1.0:
            raise ValueError(f"lidar_dropout_prob must be in [0, 1], got {self.lidar_dropout_prob}")

    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> FaultParams:
        if not isinstance(data, dict):
            raise FaultConfigError(f"{source}: expected a mapping of fault names to numbers")
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise FaultConfigError(
                    f"{source}: unknown key {key!r} (known: {', '.join(sorted(known))})")
        try:
            return cls(**data)
        except (TypeError, ValueError) as exc:
            raise FaultConfigError(f"{source}: {exc}") from exc

    @classmethod
    def from_yaml(cls, path: str | Path) -> FaultParams:
        p = Path(path)
        try:
            data = yaml.safe_load(p.read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as exc:
            raise FaultConfigError(f"{p}: cannot read fault file: {exc}") from exc
        return cls.from_dict(data if data is not None else {}, str(p))

    @property
    def any(self) -> bool:
        return any(getattr(self, f.name) for f in fields(self))


def _in_window(now_s: float, at_s: float, duration_s: float) -> bool:
    return duration_s > 0.0 and at_s <= now_s < at_s + duration_s


class Faults:
    """Decides, packet by packet, what the faults do; owns its seeded generator."""

    def __init__(self, params: FaultParams, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        self._frozen: dict[str, Any] = {}
        self.dropped_out = 0
        self.dropped_in = 0

    def link_down(self, now_s: float) -> bool:
        p = self.params
        return _in_window(now_s, p.link_drop_at_s, p.link_drop_s)

    def _lost(self) -> bool:
        return self.params.loss_pct > 0.0 and self.rng.random() * 100.0 < self.params.loss_pct

    def drop_incoming(self, now_s: float) -> bool:
        drop = self.link_down(now_s) or self._lost()
        self.dropped_in += drop
        return drop

    def outgoing_delay_s(self, now_s: float) -> float | None:
        """Delay for an outgoing packet, or None if it is lost."""
        if self.link_down(now_s) or self._lost():
            self.dropped_out += 1
            return None
        return self.params.latency_ms / 1000.0

    def drop_scan(self) -> bool:
        p = self.params.lidar_dropout_prob
        return p > 0.0 and self.rng.random() < p

    def gps(self, msg: Any, now_s: float, ardupilot: bool) -> Any | None:
        """The message as the firmware sends it while its GPS is lost (see the module
        docstring), None when it sends none; msg itself outside the window."""
        p = self.params
        if not _in_window(now_s, p.gps_loss_at_s, p.gps_loss_s):
            return msg
        kind = msg.get_type()
        if kind == "GPS_RAW_INT":
            msg.fix_type, msg.satellites_visible = _NO_FIX, 3
        elif kind == "SYS_STATUS" and not ardupilot:
            msg.onboard_control_sensors_health &= ~_SENSOR_GPS
        elif kind == "EKF_STATUS_REPORT" and now_s >= p.gps_loss_at_s + GPS_LOSS_EKF_S:
            msg.flags &= ~_EKF_HORIZ
        elif kind == "LOCAL_POSITION_NED" and not ardupilot and (
                now_s >= p.gps_loss_at_s + PX4_NOAID_TIMEOUT_S):
            return None
        return msg

    def odometry(self, msg: Any, now_s: float) -> Any:
        """The odometry message actually sent: frozen copy, NaN-filled, or msg itself."""
        kind = msg.get_type()
        if kind not in ODOMETRY_MESSAGES:
            return msg
        p = self.params
        if _in_window(now_s, p.odom_freeze_at_s, p.odom_freeze_s):
            return self._frozen.setdefault(kind, msg)
        self._frozen.pop(kind, None)
        if _in_window(now_s, p.nan_at_s, p.nan_s) and kind != "ATTITUDE":
            for name, ftype in zip(msg.fieldnames, msg.fieldtypes, strict=True):
                if name in _NAN_FIELDS and ftype == "float":
                    setattr(msg, name, math.nan)
        if p.pos_jump_m > 0.0 and now_s >= p.pos_jump_at_s and kind != "ATTITUDE" \
                and kind != "GLOBAL_POSITION_INT":
            msg.x += p.pos_jump_m
            if kind == "ODOMETRY":
                msg.reset_counter = (msg.reset_counter + 1) & 0xFF
        return msg
