"""The ground-station endpoint (--gcs, like SITL's 14550): a pilot arms, takes off, moves
the sticks (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) and changes modes; the companion link sees
the same vehicle. Also: --record is written on SIGTERM."""

import json
import time

import pytest

from tests.integration.support import (
    SimProcess,
    client,
    command,
    drain,
    free_udp_port,
    wait_msg,
)

POSCTL = 3 << 16
HOLD = (4 << 16) | (3 << 24)


def _empty_world(tmp_path):
    f = tmp_path / "empty.yaml"
    f.write_text("name: empty\ncylinders: []\nstart: [0.0, 0.0, 1.5]\ngoal: [18.0, 0.0, 1.5]\n")
    return f


def _hold_sticks(conn, seconds, send):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        send()
        time.sleep(0.05)


def test_gcs_pilot_sticks_and_modes(tmp_path):
    p_comp, p_gcs = free_udp_port(), free_udp_port()
    comp, gcs = client(p_comp), client(p_gcs, sysid=255, compid=190)
    record = tmp_path / "rec.json"
    args = ["--world", str(_empty_world(tmp_path)), "--autopilot", "px4",
            "--connect", f"udpout:127.0.0.1:{p_comp}", "--gcs", f"udpout:127.0.0.1:{p_gcs}",
            "--speed", "4", "--boot-time", "0.5", "--record", str(record)]
    with SimProcess(args, tmp_path / "sim.log") as sim:
        wait_msg(comp, "HEARTBEAT", 5.0)
        wait_msg(gcs, "HEARTBEAT", 5.0)
        wait_msg(gcs, "SYS_STATUS", 3.0, lambda m: m.onboard_control_sensors_health & 1 << 28)
        assert command(gcs, 400, 1).result == 0
        assert command(gcs, 22, 0, 0, 0, 0, 0, 0, float("nan")).result == 0
        wait_msg(gcs, "EXTENDED_SYS_STATE", 10.0, lambda m: m.landed_state == 2)  # in air
        wait_msg(comp, "HEARTBEAT", 5.0, lambda m: m.custom_mode == HOLD)

        # full forward stick in Hold: PX4 hands over to Position mode and flies forward (north)
        _hold_sticks(gcs, 1.0, lambda: gcs.mav.manual_control_send(1, 1000, 0, 500, 0, 0))
        wait_msg(comp, "HEARTBEAT", 3.0, lambda m: m.custom_mode == POSCTL)
        drain(gcs)
        lpn = wait_msg(gcs, "LOCAL_POSITION_NED", 2.0)
        assert lpn.vx > 1.5 and abs(lpn.vy) < 0.2
        # roll right through RC override: east
        _hold_sticks(gcs, 1.0, lambda: gcs.mav.rc_channels_override_send(
            1, 1, 2000, 1500, 1500, 1500, 0, 0, 0, 0))
        drain(gcs)
        lpn = wait_msg(gcs, "LOCAL_POSITION_NED", 2.0)
        assert lpn.vy > 1.5
        # back to Hold with a SET_MODE message; sticks released
        gcs.mav.rc_channels_override_send(1, 1, 0, 0, 0, 0, 0, 0, 0, 0)
        drain(comp)
        gcs.mav.set_mode_send(1, 1, HOLD)
        text = wait_msg(comp, "STATUSTEXT", 3.0, lambda m: "AUTO.LOITER" in m.text)
        assert text.severity == 6
        wait_msg(comp, "HEARTBEAT", 3.0, lambda m: m.custom_mode == HOLD)
        assert sim.alive()
    assert sim.proc.returncode == 0
    rec = json.loads(record.read_text())
    kinds = [e["kind"] for e in rec["events"]]
    assert "arm" in kinds and kinds.count("mode") >= 3
    assert rec["summary"]["samples"] > 100 and rec["summary"]["collisions"] == 0


def test_home_is_configurable_and_companion_broadcasts_reach_the_gcs(tmp_path):
    # --home sets HOME_POSITION / GLOBAL_POSITION_INT; the companion's STATUSTEXT and
    # NAMED_VALUE_FLOAT (no target) are forwarded to the ground station, a setpoint is not
    p_comp, p_gcs = free_udp_port(), free_udp_port()
    comp, gcs = client(p_comp), client(p_gcs, sysid=255, compid=190)
    args = ["--world", str(_empty_world(tmp_path)), "--autopilot", "ardupilot",
            "--connect", f"udpout:127.0.0.1:{p_comp}", "--gcs", f"udpout:127.0.0.1:{p_gcs}",
            "--speed", "4", "--boot-time", "0.5", "--home", "59.3293,18.0686,30"]
    with SimProcess(args, tmp_path / "sim.log"):
        wait_msg(comp, "HEARTBEAT", 5.0)
        home = None
        for _ in range(20):
            comp.mav.command_long_send(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)
            try:
                home = wait_msg(comp, "HOME_POSITION", 0.5)
                break
            except AssertionError:
                continue
        assert home is not None
        assert (home.latitude, home.longitude, home.altitude) == (593293000, 180686000, 30000)
        drain(gcs)
        comp.mav.statustext_send(6, b"scp: FLYING wp 1/3, 5.0 m to go")
        comp.mav.named_value_float_send(0, b"scp_wp_m", 5.0)
        comp.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0x0DC7, 0, 0, 0, 0, 0, 0,
                                                    0, 0, 0, 0, 0)
        text = wait_msg(gcs, "STATUSTEXT", 3.0, lambda m: m.get_srcComponent() == 196)
        assert text.text == "scp: FLYING wp 1/3, 5.0 m to go" and text.get_srcSystem() == 1
        value = wait_msg(gcs, "NAMED_VALUE_FLOAT", 3.0)
        assert value.name == "scp_wp_m" and value.get_srcComponent() == 196
        with pytest.raises(AssertionError, match="no SET_POSITION_TARGET_LOCAL_NED"):
            wait_msg(gcs, "SET_POSITION_TARGET_LOCAL_NED", 0.5)  # targeted: not forwarded
