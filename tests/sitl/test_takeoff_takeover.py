"""A pilot who takes the vehicle during the daemon's own takeoff keeps it (``make test-sitl``;
skipped with the reason when ../shared/sitl is absent).

The daemon arms and takes off (``auto_arm_takeoff``); 0.3 m into the climb a ground station
selects the mode a pilot would: AUTO.LAND on PX4 (AUTO.TAKEOFF's climb interrupted; POSCTL
would need a radio), LOITER on ArduCopter (which takes off in GUIDED and never leaves it by
itself). The daemon must leave at once (exit 4, ``pilot_takeover``) and never ask for its
mode or a takeoff again: before, a PX4 vehicle landed by the pilot was taken off again, and an
ArduCopter one switched back to GUIDED at 90 % of the takeoff altitude. On the firmware and
on the stand-in's matching personality.
"""

from __future__ import annotations

import contextlib
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from companion.cli.processes import free_udp_port, stop_process
from companion.link.modes import ARDUCOPTER_MODE_NUMBERS, mode_name, px4_custom_mode
from tests.sitl.harness import (
    BIN,
    REPO,
    STANDIN_BOOT_S,
    _daemon_argv,
    flight_states,
    proxy_argv,
    start_firmware,
)

WORLD = "forest_a"
CLIMBED_M = 0.3  # the pilot's switch comes this far up, well short of either takeoff's end
PILOT_MODE = {"px4": ("AUTO.LAND", px4_custom_mode(4, 6)),
              "arducopter": ("LOITER", ARDUCOPTER_MODE_NUMBERS["LOITER"])}
OURS = {"px4": {"AUTO.TAKEOFF", "OFFBOARD"}, "arducopter": {"GUIDED"}}
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MSG_LOCAL_POSITION_NED = 32
CUSTOM_ARMED = 1 | 128  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | SAFETY_ARMED


@contextlib.contextmanager
def _vehicle(kind: str, target: str, tmp: Path) -> Iterator[tuple[object, subprocess.Popen]]:
    """The firmware (through ``scp-sim proxy``) or the stand-in, the daemon flying it, and a
    ground station's pymavlink connection: (gcs, daemon)."""
    from pymavlink import mavutil

    procs: list[subprocess.Popen] = []
    logs = [(tmp / "companion.err").open("w"), (tmp / "vehicle.log").open("w")]
    firmware = None
    daemon_port, gcs_port = free_udp_port(), free_udp_port()
    argv = _daemon_argv(tmp, WORLD, daemon_port, 120.0)
    try:
        if target == "sitl":
            firmware = start_firmware(kind, tmp, gcs_port=gcs_port)
            procs.append(firmware.popen(proxy_argv(WORLD, firmware.url, daemon_port), cwd=REPO,
                                        stdout=logs[1], stderr=subprocess.STDOUT))
            gcs = firmware.connect(firmware.gcs_url)
            daemon = firmware.popen(argv, cwd=REPO, stdout=subprocess.DEVNULL, stderr=logs[0])
        else:
            procs.append(subprocess.Popen(
                [str(BIN / "scp-sim"), "--world", WORLD,
                 "--autopilot", "px4" if kind == "px4" else "ardupilot",
                 "--connect", f"udpout:127.0.0.1:{daemon_port}",
                 "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--boot-time", str(STANDIN_BOOT_S),
                 "--log-level", "WARNING"], cwd=REPO, stdout=logs[1], stderr=subprocess.STDOUT))
            gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=245,
                                             source_component=190)
            daemon = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.DEVNULL, stderr=logs[0])
        procs.append(daemon)
        yield gcs, daemon
    finally:
        for proc in reversed(procs):
            stop_process(proc)
        if firmware is not None:
            firmware.stop()
        for f in logs:
            f.close()


def _states(tmp: Path) -> list[tuple[str, str, str]]:
    return [(r["from_state"], r["to_state"], r["reason"]) for r in flight_states(tmp / "logs")]


@pytest.mark.parametrize("target", ["sitl", "scp-sim"])
@pytest.mark.parametrize("kind", ["px4", "arducopter"])
def test_a_pilot_mode_during_our_takeoff_ends_the_flight_and_stays(tmp_path, kind, target):
    pilot_name, pilot_custom = PILOT_MODE[kind]
    autopilot = "px4" if kind == "px4" else "ardupilot"
    with _vehicle(kind, target, tmp_path) as (gcs, daemon):
        modes: list[tuple[float, str]] = []  # (t, mode) on every change the GCS sees
        height_m = 0.0
        deadline = time.monotonic() + 150.0
        next_ask = 0.0
        while not (modes and modes[-1][1] in OURS[kind] and height_m > CLIMBED_M):
            assert time.monotonic() < deadline, f"never climbing: modes {modes}"
            assert daemon.poll() is None, f"daemon exited {daemon.returncode}: {_states(tmp_path)}"
            if time.monotonic() > next_ask:  # Copter streams nothing unasked on SERIAL1
                next_ask = time.monotonic() + 2.0
                gcs.mav.command_long_send(1, 1, MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                          MSG_LOCAL_POSITION_NED, 100_000, 0, 0, 0, 0, 0)
            m = gcs.recv_match(type=["HEARTBEAT", "LOCAL_POSITION_NED"], blocking=True,
                               timeout=0.2)
            if m is None or m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
                continue
            if m.get_type() == "LOCAL_POSITION_NED":
                height_m = -m.z if m.z < 0 else 0.0
            elif not modes or modes[-1][1] != mode_name(autopilot, m.custom_mode):
                modes.append((time.monotonic(), mode_name(autopilot, m.custom_mode)))
        sent_s = time.monotonic()
        gcs.mav.command_long_send(1, 1, MAV_CMD_DO_SET_MODE, 0, CUSTOM_ARMED,
                                  *_set_mode_params(kind, pilot_custom), 0, 0, 0, 0)
        while time.monotonic() < sent_s + 15.0 and (
                daemon.poll() is None or time.monotonic() < sent_s + 5.0):
            m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() == 1 and m.get_srcComponent() == 1 and \
                    modes[-1][1] != mode_name(autopilot, m.custom_mode):
                modes.append((time.monotonic(), mode_name(autopilot, m.custom_mode)))
        rc = daemon.poll()
        states = _states(tmp_path)
    after = [name for t, name in modes if t > sent_s]
    print(f"TAKEOFF_TAKEOVER {kind} {target}: rc {rc}, modes after the switch {after}, "
          f"last states {states[-2:]}")
    assert rc == 4, (rc, states[-3:], after)
    assert ("TAKEOFF", "PILOT", f"reason=pilot_takeover mode={'land' if kind == 'px4' else 'hold'}"
            ) in states, states
    assert after and after[0] == pilot_name, after
    assert not set(after) & OURS[kind], f"the daemon took the vehicle back: {after}"


def _set_mode_params(kind: str, custom_mode: int) -> tuple[float, float]:
    """DO_SET_MODE's param2 and param3 for a custom mode: PX4's main and sub mode, Copter's
    mode number."""
    if kind == "px4":
        return float((custom_mode >> 16) & 0xFF), float((custom_mode >> 24) & 0xFF)
    return float(custom_mode), 0.0
