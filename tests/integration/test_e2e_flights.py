"""End to end: `scp-sim` and `scp-companion run` as separate processes over UDP loopback.

Between them sits a tiny MAVLink relay (this file) that forwards datagrams both ways, notes
when each message id last went from the daemon to the autopilot (so a test can tell when the
last setpoint arrived, on the test's own clock), and can drop chosen message ids for a while
(a LiDAR outage). Every flight is real time and short; all are marked slow.
"""

from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from companion.cli.processes import free_udp_port, stop_process

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
MSG_SET_POSITION_TARGET_LOCAL_NED = 84
MSG_OBSTACLE_DISTANCE = 330


def mavlink_msgid(data: bytes) -> int | None:
    """Message id of a MAVLink 1 or 2 datagram (one message per datagram, as pymavlink sends)."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | (data[8] << 8) | (data[9] << 16)
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return None


class Relay:
    """UDP relay: the sim sends to ``sim_port``; the daemon listens on ``daemon_port``."""

    def __init__(self, daemon_port: int) -> None:
        self.sim_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sim_sock.bind(("127.0.0.1", 0))
        self.sim_port = self.sim_sock.getsockname()[1]
        self.daemon_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.daemon_sock.bind(("127.0.0.1", 0))
        self.daemon_addr = ("127.0.0.1", daemon_port)
        self.sim_addr: tuple[str, int] | None = None
        self.drop_to_daemon: set[int] = set()
        self.last_from_daemon_s: dict[int, float] = {}
        self.count_from_daemon: dict[int, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        socks = [self.sim_sock, self.daemon_sock]
        while not self._stop.is_set():
            ready, _, _ = select.select(socks, [], [], 0.05)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                now = time.monotonic()
                if not self._passes(now):
                    continue
                mid = mavlink_msgid(data)
                if sock is self.sim_sock:
                    self.sim_addr = addr
                    if mid not in self.drop_to_daemon:
                        self.daemon_sock.sendto(data, self.daemon_addr)
                else:
                    self._from_daemon(mid, now)
                    if self.sim_addr is not None:
                        self.sim_sock.sendto(data, self.sim_addr)

    def _passes(self, now_s: float) -> bool:
        """Whether a datagram read at now_s is relayed (this relay: always)."""
        return True

    def _from_daemon(self, mid: int | None, now_s: float) -> None:
        """Count a message of id mid from the daemon."""
        if mid is not None:
            self.last_from_daemon_s[mid] = now_s
            self.count_from_daemon[mid] = self.count_from_daemon.get(mid, 0) + 1

    def inject_to_daemon(self, data: bytes) -> None:
        """Send raw bytes to the daemon from the autopilot's address (as if the sim sent them)."""
        self.daemon_sock.sendto(data, self.daemon_addr)

    def setpoints(self) -> int:
        return self.count_from_daemon.get(MSG_SET_POSITION_TARGET_LOCAL_NED, 0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.sim_sock.close()
        self.daemon_sock.close()


# Flights get 150 s of daemon time: forest_a takes 19-37 s when the planner finds its way at
# once, but it sometimes circles the trunk cluster at (7-11, 2-5) m for a minute first (one
# clean-clone CI run timed out at 90 s while the vehicle was 5 m from the goal and closing).
class Flight:
    """One scp-sim + scp-companion pair through a relay; cleans both up. goal: one --goal,
    several (waypoints in order), or () to fly the config's own goal / waypoints."""

    def __init__(self, tmp: Path, autopilot: str = "px4", world: str = "forest_a",
                 goal: str | tuple[str, ...] = "18,0,1.5", sim_args: tuple[str, ...] = (),
                 config: Path | None = None, timeout_s: float = 150.0, gcs: bool = False):
        self.tmp = tmp
        self.daemon_port = free_udp_port()
        self.relay = Relay(self.daemon_port)
        self.record = tmp / "record.json"
        self.summary = tmp / "summary.json"
        self.gcs_port = free_udp_port() if gcs else None
        boot = "2" if autopilot == "ardupilot" else "1"
        sim_cmd = [str(BIN / "scp-sim"), "--world", world, "--autopilot", autopilot,
                   "--connect", f"udpout:127.0.0.1:{self.relay.sim_port}",
                   "--record", str(self.record), "--boot-time", boot, "--log-level", "WARNING",
                   *sim_args]
        if self.gcs_port is not None:
            sim_cmd += ["--gcs", f"udpout:127.0.0.1:{self.gcs_port}"]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.sim_log = open(tmp / "sim.log", "w")  # noqa: SIM115 - closed in finish()
        self.sim = subprocess.Popen(sim_cmd, stdout=self.sim_log, stderr=subprocess.STDOUT,
                                    env=env, cwd=REPO)
        cmd = [str(BIN / "scp-companion"), "run",
               "--config", str(config or REPO / "configs" / "sim.yaml"),
               "--connect", f"udpin:127.0.0.1:{self.daemon_port}",
               *[arg for g in ((goal,) if isinstance(goal, str) else goal)
                 for arg in ("--goal", g)],
               "--log-dir", str(tmp / "logs"), "--summary-json", str(self.summary),
               "--timeout-s", str(timeout_s)]
        self.out = open(tmp / "companion.out", "w")  # noqa: SIM115 - closed in finish()
        self.err = open(tmp / "companion.err", "w")  # noqa: SIM115
        self.companion = subprocess.Popen(cmd, stdout=self.out, stderr=self.err, env=env,
                                          cwd=REPO)

    def wait(self, timeout_s: float = 180.0) -> int:
        try:
            return self.companion.wait(timeout_s)
        finally:
            self.finish()

    def finish(self) -> None:
        for proc in (self.companion, self.sim):
            stop_process(proc)
        self.relay.close()
        for fh in (self.sim_log, self.out, self.err):
            fh.close()

    def sim_record(self) -> dict:
        return json.loads(self.record.read_text())["summary"]

    def daemon_summary(self) -> dict:
        return json.loads(self.summary.read_text())

    def flight_log(self) -> list[dict]:
        logs = sorted((self.tmp / "logs").glob("flight-*.jsonl"))
        assert logs, "no flight log written"
        return [json.loads(line) for line in logs[-1].read_text().splitlines() if line.strip()]

    def states(self) -> list[str]:
        return [r["to_state"] for r in self.flight_log() if r["kind"] == "state"]

    def wait_for_state(self, state: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.companion.poll() is not None:
                raise AssertionError(f"daemon exited before {state}: {self.tail()}")
            logs = sorted((self.tmp / "logs").glob("flight-*.jsonl"))
            if logs and f'"to_state":"{state}"' in logs[-1].read_text():
                return
            time.sleep(0.1)
        raise AssertionError(f"no {state} within {timeout_s} s: {self.tail()}")

    def tail(self) -> str:
        """What a failure message needs: the daemon's last status lines and state changes, and
        the simulator's last events (a crash, a disarm, a mode change and why)."""
        if not self.err.closed:
            self.err.flush()
        parts = [(self.tmp / "companion.err").read_text()[-800:]]
        logs = sorted((self.tmp / "logs").glob("flight-*.jsonl"))
        if logs:
            rows = [json.loads(line) for line in logs[-1].read_text().splitlines()
                    if '"kind":"state"' in line and line.endswith("}")][-6:]
            parts.append("daemon states:\n" + "\n".join(
                f"  t={r['t']:.2f} {r['from_state']}->{r['to_state']} {r.get('reason', '')}"
                for r in rows))
        try:
            events = json.loads(self.record.read_text())["events"][-8:]
        except (OSError, ValueError, KeyError):  # not written (yet), or half written
            events = []
        if events:
            parts.append("sim events:\n" + "\n".join(
                f"  t={e['time_s']:.2f} {e['kind']} {e['text']}" for e in events))
        return "\n".join(parts)


def check_clean_arrival(f: Flight, rc: int) -> dict:
    assert rc == 0, f.tail()
    s = f.daemon_summary()
    assert s["reached"] and s["reason"] == "reached"
    rec = f.sim_record()
    assert rec["collisions"] == 0
    assert rec["final_goal_distance_m"] < 1.0
    return s


@pytest.mark.slow
def test_px4_flies_forest_a_to_the_goal(tmp_path):
    f = Flight(tmp_path, "px4")
    s = check_clean_arrival(f, f.wait())
    assert s["path_length_m"] >= 17.0 and s["planner_hz_median"] > 3
    assert s["min_clearance_m"] is not None and s["min_clearance_m"] > 0.0
    # the daemon's own CPU, whole run and per second of flight (one core = 1.0)
    assert s["cpu_s"] > 0.0 and 0.0 < s["cpu_share"] < 1.0
    assert s["setpoint_gap_max_ms"] < 250.0


@pytest.mark.slow
def test_px4_flies_forest_a_with_a_fine_mode_lidar(tmp_path):
    # 4 OBSTACLE_DISTANCE messages per revolution: the daemon must assemble them
    f = Flight(tmp_path, "px4", sim_args=("--lidar-fine",))
    s = check_clean_arrival(f, f.wait())
    assert s["min_clearance_m"] is not None and s["min_clearance_m"] > 0.0
    assert not any(k.startswith("scan_") for k in s["rejected"]), s["rejected"]


@pytest.mark.slow
def test_csv_flight_log_and_plot(tmp_path):
    cfg = tmp_path / "mission.yaml"
    cfg.write_text((REPO / "configs" / "sim.yaml").read_text().replace(
        "format: jsonl", "format: csv"))
    f = Flight(tmp_path, "px4", config=cfg)
    check_clean_arrival(f, f.wait())
    (log,) = (tmp_path / "logs").glob("flight-*.csv")
    lines = log.read_text().splitlines()
    assert lines[0].startswith("t,state,north_m,east_m,down_m,") and len(lines) > 100
    assert any(",FLYING," in line for line in lines)
    png = tmp_path / "path.png"
    out = subprocess.run([str(BIN / "scp-companion"), "plot", str(log), "--out", str(png)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_ardupilot_flies_forest_a_to_the_goal(tmp_path):
    # GUIDED flies the last velocity for GUID_TIMEOUT if our stream stops, and the daemon keeps
    # every setpoint one that such a blind coast survives. At the firmware default (3 s) that
    # slows the vehicle near every trunk (68 s to timeouts measured); as the README advises,
    # the vehicle (here the simulator) sets GUID_TIMEOUT to 1 s, and the daemon reads it.
    f = Flight(tmp_path, "ardupilot", sim_args=("--guid-timeout", "1"))
    check_clean_arrival(f, f.wait())
    out = (tmp_path / "companion.out").read_text()
    assert "autopilot param GUID_TIMEOUT=1.00 s: a link loss coasts 1.30 s" in out, f.tail()
    assert "ARRIVED" in f.states()


@pytest.mark.slow
def test_pilot_takeover_stops_setpoints_at_once(tmp_path):
    from pymavlink import mavutil

    f = Flight(tmp_path, "px4", gcs=True)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{f.gcs_port}", source_system=255,
                                     source_component=190)
    try:
        assert gcs.wait_heartbeat(timeout=20), "no HEARTBEAT on the ground-station endpoint"
        f.wait_for_state("FLYING", 60.0)
        time.sleep(3.0)
        assert f.relay.setpoints() > 20
        # the pilot takes the sticks (centred) and POSCTL (main mode 3); PX4 refuses POSCTL
        # in the air without manual control
        for _ in range(3):
            gcs.mav.manual_control_send(1, 0, 0, 500, 0, 0)
            time.sleep(0.05)
        base = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | \
            mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        sent_s = time.monotonic()
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
                                  base, 3, 0, 0, 0, 0, 0)
        for _ in range(10):  # sticks keep coming, as from a radio
            gcs.mav.manual_control_send(1, 0, 0, 500, 0, 0)
            time.sleep(0.05)
        rc = f.companion.wait(30)
        time.sleep(2.0)
        last_s = f.relay.last_from_daemon_s[MSG_SET_POSITION_TARGET_LOCAL_NED]
        n_after_exit = f.relay.setpoints()
        time.sleep(1.0)
        assert f.relay.setpoints() == n_after_exit, "setpoints resumed after takeover"
    finally:
        f.finish()
        gcs.close()
    print(f"takeover: last setpoint {1e3 * (last_s - sent_s):.0f} ms after the mode command")
    assert rc == 4, f.tail()
    assert last_s - sent_s < 0.3, f"last setpoint {last_s - sent_s:.3f} s after the mode change"
    assert f.daemon_summary()["reason"] == "pilot_takeover"
    assert "PILOT" in f.states()


@pytest.mark.slow
def test_lidar_outage_brakes_and_flight_resumes(tmp_path):
    f = Flight(tmp_path, "px4")
    try:
        f.wait_for_state("FLYING", 60.0)
        time.sleep(3.0)
        f.relay.drop_to_daemon.add(MSG_OBSTACLE_DISTANCE)
        f.wait_for_state("BRAKING", 2.0)
        time.sleep(1.0)
        f.relay.drop_to_daemon.discard(MSG_OBSTACLE_DISTANCE)
        rc = f.companion.wait(180)
    finally:
        f.finish()
    check_clean_arrival(f, rc)
    log = f.flight_log()
    states = [r for r in log if r["kind"] == "state"]
    i = next(i for i, r in enumerate(states) if r["to_state"] == "BRAKING")
    assert "stale_scan" in states[i]["reason"]
    assert states[i + 1]["to_state"] == "FLYING"
    braking_t = states[i]["t"]
    resumed_t = states[i + 1]["t"]
    brake = [r for r in log if r["kind"] == "setpoint" and braking_t <= r["t"] < resumed_t]
    # the brake: zero velocity, less the integral PX4's loop holds (a counter-steer)
    assert brake and all(r["source"] == "zero" for r in brake)
    assert all(np.hypot(*r["vel_ned_m_s"][:2]) < 0.8 for r in brake)


# A 4 s link drop 10 s in. On the ideal vehicle: the PX4-fitted one's position drift (a random
# walk, docs/firmware-differences.md row 13) carried the vehicle, holding in POSCTL with the
# link down, 0.6 m into a trunk 0.84 m away in one CI run; these tests are about what the
# daemon does when the link drops and returns, not about PX4's drift while nobody commands it.
LINK_DROP = ("--link-drop", "10:4", "--vehicle", "ideal")


@pytest.mark.slow
def test_link_drop_autopilot_holds_daemon_does_not_reengage(tmp_path):
    # sim seconds: boot 1 s, takeoff, engage at about 5-6 s; drop the link for 4 s at 10 s
    f = Flight(tmp_path, "px4", sim_args=LINK_DROP)
    rc = f.wait(90)
    assert rc == 5, f.tail()
    assert f.daemon_summary()["reason"] == "link_lost"
    assert f.sim_record()["collisions"] == 0
    events = json.loads(f.record.read_text())["events"]
    modes = [e["text"] for e in events if e["kind"] == "mode"]
    assert any(m.startswith("OFFBOARD ->") for m in modes), modes  # autopilot failed over


@pytest.mark.slow
def test_link_drop_reengages_when_configured(tmp_path):
    cfg = tmp_path / "mission.yaml"
    text = (REPO / "configs" / "sim.yaml").read_text()
    cfg.write_text(text.replace("reengage_after_link_loss: false",
                                "reengage_after_link_loss: true"))
    f = Flight(tmp_path, "px4", sim_args=LINK_DROP, config=cfg)
    check_clean_arrival(f, f.wait())
    states = f.states()
    assert "WAIT_LINK" in states[2:] and states.count("FLYING") >= 2
