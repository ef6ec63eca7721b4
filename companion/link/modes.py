"""Flight-mode numbers of PX4 and ArduPilot Copter, and HEARTBEAT custom_mode decoding.

PX4 packs its mode as ``main << 16 | sub << 24`` in HEARTBEAT custom_mode; ArduPilot Copter
sends the mode number itself. Names follow the autopilots' own (QGroundControl shows the same).
"""

from __future__ import annotations

# PX4 main modes (px4_custom_mode.h) and AUTO sub modes.
PX4_MAIN_MODES = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
    9: "TERMINATION",
}
PX4_AUTO_SUB_MODES = {
    1: "READY",
    2: "TAKEOFF",
    3: "LOITER",
    4: "MISSION",
    5: "RTL",
    6: "LAND",
    8: "FOLLOW_TARGET",
    9: "PRECLAND",
}
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_AUTO = 4
PX4_SUB_LOITER = 3
PX4_SUB_LAND = 6

# ArduPilot Copter flight modes (ArduCopter/mode.h).
ARDUCOPTER_MODES = {
    0: "STABILIZE",
    1: "ACRO",
    2: "ALT_HOLD",
    3: "AUTO",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    7: "CIRCLE",
    9: "LAND",
    11: "DRIFT",
    13: "SPORT",
    14: "FLIP",
    15: "AUTOTUNE",
    16: "POSHOLD",
    17: "BRAKE",
    18: "THROW",
    19: "AVOID_ADSB",
    20: "GUIDED_NOGPS",
    21: "SMART_RTL",
}
ARDUCOPTER_MODE_NUMBERS = {name: number for number, name in ARDUCOPTER_MODES.items()}
ARDUCOPTER_GUIDED = 4


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT custom_mode of a PX4 main/sub mode."""
    return (main << 16) | (sub << 24)


def px4_main_sub(custom_mode: int) -> tuple[int, int]:
    """(main, sub) PX4 modes from a HEARTBEAT custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def px4_mode_name(custom_mode: int) -> str:
    """PX4 mode name: "OFFBOARD", "AUTO.LOITER", ... or "UNKNOWN(custom_mode)"."""
    main, sub = px4_main_sub(custom_mode)
    name = PX4_MAIN_MODES.get(main)
    if name is None:
        return f"UNKNOWN({custom_mode})"
    if main == PX4_MAIN_AUTO:
        return f"AUTO.{PX4_AUTO_SUB_MODES.get(sub, f'UNKNOWN({sub})')}"
    return name


def arducopter_mode_name(custom_mode: int) -> str:
    """ArduCopter mode name or "UNKNOWN(custom_mode)"."""
    return ARDUCOPTER_MODES.get(custom_mode, f"UNKNOWN({custom_mode})")


def is_offboard_mode(autopilot: str, custom_mode: int) -> bool:
    """True in the mode where an offboard computer commands velocity (PX4 OFFBOARD,
    ArduPilot GUIDED)."""
    if autopilot == "px4":
        return px4_main_sub(custom_mode)[0] == PX4_MAIN_OFFBOARD
    if autopilot == "ardupilot":
        return custom_mode == ARDUCOPTER_GUIDED
    return False


def mode_name(autopilot: str, custom_mode: int) -> str:
    """Decoded mode name for this autopilot kind."""
    if autopilot == "px4":
        return px4_mode_name(custom_mode)
    if autopilot == "ardupilot":
        return arducopter_mode_name(custom_mode)
    return f"UNKNOWN({custom_mode})"
