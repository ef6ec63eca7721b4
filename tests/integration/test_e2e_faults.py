"""End to end faults for docs/faults.md: scp-sim and scp-companion as separate processes over
UDP loopback (the relay of test_e2e_flights, which also times every setpoint and can flap the
link), one fault per flight: the autopilot rebooting mid-flight, an estimator reset (a 2 m
position step), a datagram flood at the daemon's port, the wall clock jumping, a full log
disk, SIGKILL and the restart systemd would make, the link flapping every second.

Each prints one ``FAULT name: ...`` line with its measured figures. All slow (real time).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from companion.cli.processes import stop_process
from tests.integration import test_e2e_flights as e2e
from tests.integration.test_e2e_flights import (
    MSG_SET_POSITION_TARGET_LOCAL_NED,
    Flight,
    Relay,
    check_clean_arrival,
)

REPO = Path(__file__).resolve().parents[2]
CLK_TCK = os.sysconf("SC_CLK_TCK")


class TimedRelay(Relay):
    """The e2e relay, plus: the arrival time of every setpoint, and ``blocked(now)``: while it
    is true nothing passes either way (a radio link that drops)."""

    def __init__(self, daemon_port: int) -> None:
        self.setpoint_s: list[float] = []
        self.blocked = lambda now_s: False
        self.dropped = 0
        super().__init__(daemon_port)

    def _passes(self, now_s: float) -> bool:
        if self.blocked(now_s):
            self.dropped += 1
            return False
        return True

    def _from_daemon(self, mid: int | None, now_s: float) -> None:
        if mid == MSG_SET_POSITION_TARGET_LOCAL_NED:
            self.setpoint_s.append(now_s)
        super()._from_daemon(mid, now_s)

    def gap_max_ms(self, t0_s: float, t1_s: float) -> float:
        """Largest gap between setpoints arriving in [t0_s, t1_s] (the window's edges count)."""
        times = [t0_s, *[t for t in self.setpoint_s if t0_s <= t <= t1_s], t1_s]
        return 1e3 * float(np.max(np.diff(times)))


@pytest.fixture
def timed(monkeypatch):
    """Flights made in the test use TimedRelay."""
    monkeypatch.setattr(e2e, "Relay", TimedRelay)


def cpu_s(pid: int) -> float:
    """utime + stime of a process, seconds (every thread)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def sim_events(f: Flight) -> list[dict]:
    return json.loads(f.record.read_text())["events"]


def state_records(log: list[dict]) -> list[dict]:
    return [r for r in log if r["kind"] == "state"]


def read_log(path_glob: Path) -> list[dict]:
    logs = sorted(path_glob.parent.glob(path_glob.name))
    assert logs, f"no log {path_glob}"
    return [json.loads(line) for line in logs[-1].read_text().splitlines() if line.strip()]


# ------------------------------------------------------------------ autopilot reboot
@pytest.mark.slow
def test_autopilot_reboot_mid_flight_is_a_deliberate_end(tmp_path, timed):
    """scp-sim is killed mid-flight and started again at once (a flight controller that
    rebooted: it comes back disarmed on the ground, from the same address)."""
    f = Flight(tmp_path, "px4")
    try:
        f.wait_for_state("FLYING", 60.0)
        time.sleep(3.0)
        killed_s = time.monotonic()
        f.sim.kill()
        f.sim.wait()
        f.sim_log.close()
        f.sim_log = open(tmp_path / "sim2.log", "w")  # noqa: SIM115 - closed in finish()
        f.sim = subprocess.Popen(f.sim.args, stdout=f.sim_log, stderr=subprocess.STDOUT,
                                 cwd=REPO)
        rc = f.companion.wait(30)
        ended_s = time.monotonic()
        last_sp_s = f.relay.last_from_daemon_s[MSG_SET_POSITION_TARGET_LOCAL_NED]
    finally:
        f.finish()
    states = state_records(f.flight_log())
    end = next(r for r in states if r["to_state"] in ("LINK_LOST", "DISARMED"))
    print(f"FAULT autopilot_reboot: rc {rc}, {end['to_state']} ({end['reason']}) "
          f"{ended_s - killed_s:.1f} s after the kill, last setpoint "
          f"{1e3 * (last_sp_s - killed_s):.0f} ms after it")
    assert rc in (5, 9), f.tail()
    assert f.daemon_summary()["reason"] in ("link_lost", "disarmed", "landed")
    assert not any(r["to_state"] == "ARMING" for r in states[states.index(end):])


# ------------------------------------------------------------------ estimator reset
@pytest.mark.slow
def test_ekf_reset_position_jump_of_2_m(tmp_path, timed):
    """The reported position steps 2 m north at sim second 12 (PX4: ODOMETRY.reset_counter
    goes 0 -> 1); the vehicle does not move. The daemon has no notion of the reset: it flies
    on in the shifted frame and arrives where the estimate says the goal is."""
    f = Flight(tmp_path, "px4", sim_args=("--pos-jump", "12:2"))
    rc = f.wait(180)
    log = f.flight_log()
    rec = f.sim_record()
    s = f.daemon_summary()
    odo = [r for r in log if r["kind"] == "odometry"]
    steps = np.abs(np.diff([r["pos_ned_m"][0] for r in odo]))
    states = [r["to_state"] for r in state_records(log)]
    print(f"FAULT ekf_reset_2m: rc {rc}, largest odometry step {steps.max():.2f} m, "
          f"states {states}, daemon clearance {s['min_clearance_m']:.2f} m, truth clearance "
          f"{rec['min_clearance_m']:.2f} m, collisions {rec['collisions']}, true distance to "
          f"the goal at the end {rec['final_goal_distance_m']:.2f} m, setpoint gap max "
          f"{s['setpoint_gap_max_ms']:.0f} ms")
    assert rc == 0, f.tail()
    assert rec["collisions"] == 0
    assert steps.max() > 1.5  # the step reached the daemon


# ------------------------------------------------------------------ datagram flood
FLOODER = r"""
import socket, sys, time
fd, host, port, rate, secs, payload = sys.argv[1:7]
sock = socket.socket(fileno=int(fd)) if int(fd) >= 0 else socket.socket(
    socket.AF_INET, socket.SOCK_DGRAM)
data, dest, per = bytes.fromhex(payload), (host, int(port)), int(rate) // 100
t0 = time.monotonic(); n = 0; tick = t0
while time.monotonic() - t0 < float(secs):
    for _ in range(per):
        try:
            sock.sendto(data, dest); n += 1
        except OSError:
            pass
    tick += 0.01
    time.sleep(max(0.0, tick - time.monotonic()))
print(n, time.monotonic() - t0)
"""


def stranger_heartbeat() -> bytes:
    """A valid MAVLink 2 HEARTBEAT from sysid 77 (neither our autopilot nor a peer)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None, srcSystem=77, srcComponent=1)
    return bytes(mav.heartbeat_encode(2, 12, 0, 0, 4).pack(mav))


@pytest.mark.slow
@pytest.mark.parametrize("source", ["stranger", "autopilot_address"])
def test_flood_of_10000_datagrams_a_second(tmp_path, timed, source):
    """10,000 datagrams/s for 8 s at the daemon's port while it flies: from a stranger's
    address (dropped before parsing: rejected_address), or from the autopilot's own address
    (parsed, then dropped as a stranger sysid). Setpoint gap and the daemon's CPU meanwhile."""
    f = Flight(tmp_path, "px4")
    try:
        f.wait_for_state("FLYING", 60.0)
        time.sleep(2.0)
        pid = f.companion.pid
        c0, w0 = cpu_s(pid), time.monotonic()
        time.sleep(4.0)
        calm_share = (cpu_s(pid) - c0) / (time.monotonic() - w0)
        fd = f.relay.daemon_sock.fileno() if source == "autopilot_address" else -1
        flood = subprocess.run(
            [sys.executable, "-c", FLOODER, str(fd), "127.0.0.1", str(f.daemon_port), "10000",
             "8", stranger_heartbeat().hex()], capture_output=True, text=True,
            pass_fds=(fd,) if fd >= 0 else (), check=True, timeout=30)
        t1 = time.monotonic()
        sent, secs = flood.stdout.split()
        t0 = t1 - float(secs)
        flood_share = (cpu_s(pid) - c0 - calm_share * (t0 - w0)) / (t1 - t0)
        gap_flood = f.relay.gap_max_ms(t0, t1)
        gap_before = f.relay.gap_max_ms(w0, t0)
        rc = f.companion.wait(180)
    finally:
        f.finish()
    log = f.flight_log()
    states = [r["to_state"] for r in state_records(log)]
    print(f"FAULT flood_{source}: {int(sent) / float(secs):.0f} datagrams/s for "
          f"{float(secs):.1f} s, setpoint gap max {gap_flood:.0f} ms (before {gap_before:.0f} "
          f"ms), daemon CPU {flood_share:.2f} cores (before {calm_share:.2f}), rc {rc}, "
          f"states {states}, {f.tail()[-300:]!r}")
    check_clean_arrival(f, rc)
    assert gap_flood < 1000.0  # PX4's COM_OF_LOSS_T: OFFBOARD held throughout


# ------------------------------------------------------------------ wall clock
@pytest.mark.slow
def test_wall_clock_jumps_do_not_touch_the_flight(tmp_path, timed, monkeypatch):
    """The daemon's time.time() jumps +1 h at 14 s of its life, then -2 h at 20 s (NTP
    stepping, an RTC set by hand); every timeout is on time.monotonic()."""
    monkeypatch.setenv("PYTHONPATH", f"{Path(__file__).parent / 'wallclock'}"
                       f"{os.pathsep}{os.environ.get('PYTHONPATH', '')}".rstrip(os.pathsep))
    monkeypatch.setenv("SCP_WALLCLOCK_JUMPS", "14:3600,20:-7200")
    f = Flight(tmp_path, "px4")
    rc = f.wait(180)
    s = check_clean_arrival(f, rc)
    err = (tmp_path / "companion.err").read_text()
    states = [r["to_state"] for r in state_records(f.flight_log())]
    jumps = [line for line in err.splitlines() if line.startswith("WALLCLOCK_JUMP")]
    print(f"FAULT wall_clock: {jumps}, states {states}, setpoint gap max "
          f"{s['setpoint_gap_max_ms']:.0f} ms, flight {s['flight_time_s']:.1f} s")
    assert len(jumps) == 2, err[-1500:]
    assert "BRAKING" not in states and "LINK_LOST" not in states


# ------------------------------------------------------------------ log disk full
@pytest.mark.slow
def test_a_full_log_disk_stops_the_log_not_the_flight(tmp_path, timed):
    """--log-dir on a 256 kB tmpfs (needs root to mount): the log fills in a few seconds of
    flight; the flight goes on to the goal."""
    logs = tmp_path / "logs"
    logs.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(logs)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {mounted.stderr.strip()}")
    try:
        f = Flight(tmp_path, "px4")
        rc = f.wait(180)
        s = check_clean_arrival(f, rc)
        f.out.close()
        err = (tmp_path / "companion.out").read_text()  # the daemon logs to stdout
        size = sum(p.stat().st_size for p in logs.iterdir())
        errors = [line for line in err.splitlines() if "No space left" in line]
        print(f"FAULT log_disk_full: log stopped at {size} bytes, {len(errors)} error line(s): "
              f"{errors[:1]}, flight {s['flight_time_s']:.1f} s, setpoint gap max "
              f"{s['setpoint_gap_max_ms']:.0f} ms")
        assert len(errors) == 1
    finally:
        subprocess.run(["umount", str(logs)], check=False)


# ------------------------------------------------------------------ SIGKILL + restart
@pytest.mark.slow
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_sigkill_then_restart_never_grabs_the_airborne_vehicle(tmp_path, timed, autopilot):
    """kill -9 mid-flight, then the same command again 3 s later (the unit's RestartSec):
    the new daemon finds the vehicle airborne and not taken off by it and never asks for
    OFFBOARD / GUIDED. PX4 has left OFFBOARD by then (COM_OF_LOSS_T): zero velocity is
    streamed, waiting for the pilot. ArduPilot is still in GUIDED (its last velocity ran out
    after GUID_TIMEOUT): with supervisor.fly_if_offboard_at_start false (the default since
    issue 13; true took it over and flew on) nothing is sent."""
    f = Flight(tmp_path, autopilot)
    second = None
    try:
        f.wait_for_state("FLYING", 90.0)
        time.sleep(3.0)
        f.companion.kill()
        f.companion.wait()
        killed_s = time.monotonic()
        time.sleep(3.0)
        args = [a.replace(str(tmp_path / "logs"), str(tmp_path / "logs2")).replace(
            "summary.json", "summary2.json") for a in f.companion.args]
        with open(tmp_path / "companion2.err", "w") as err2:
            second = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=err2, cwd=REPO)
            restarted_s = time.monotonic()
            time.sleep(12.0)
            n_setpoints = len([t for t in f.relay.setpoint_s if t > restarted_s])
            second.send_signal(signal.SIGTERM)
            rc2 = second.wait(20)
    finally:
        if second is not None:
            stop_process(second)
        f.finish()
    log2 = read_log(tmp_path / "logs2" / "flight-*.jsonl")
    states2 = [(r["to_state"], r["reason"]) for r in state_records(log2)]
    sources2 = {r["source"] for r in log2 if r["kind"] == "setpoint"}
    modes = [(round(e["time_s"], 1), e["text"]) for e in sim_events(f) if e["kind"] == "mode"]
    gap_s = (min(t for t in f.relay.setpoint_s if t > killed_s) - killed_s
             if n_setpoints else float("nan"))
    print(f"FAULT sigkill_restart_{autopilot}: sim modes {modes}, restarted daemon states "
          f"{states2}, its setpoints {n_setpoints} ({sources2}) first {gap_s:.1f} s after the "
          f"kill, rc {rc2}, collisions {f.sim_record()['collisions']}")
    assert rc2 == 8
    assert any(s == "WAIT_OFFBOARD" and "reason=airborne_not_ours" in r for s, r in states2)
    assert not any(s in ("PRESTREAM", "ENGAGING", "FLYING", "ARMING") for s, _ in states2)
    assert sources2 <= {"zero"}
    if autopilot == "ardupilot":  # still GUIDED: not ours, nothing sent
        assert n_setpoints == 0
    assert f.sim_record()["collisions"] == 0


# ------------------------------------------------------------------ link flapping
@pytest.mark.slow
def test_link_flapping_every_second(tmp_path, timed):
    """From the first FLYING on, the relay drops everything, both ways, for 0.5 s of every
    1 s (a Wi-Fi link at the edge of its range)."""
    f = Flight(tmp_path, "px4")
    try:
        f.wait_for_state("FLYING", 60.0)
        t0 = time.monotonic()
        f.relay.blocked = lambda now_s: (now_s - t0) % 1.0 < 0.5
        rc = f.companion.wait(180)
        t1 = time.monotonic()
    finally:
        f.finish()
    log = f.flight_log()
    states = [(r["to_state"], r["reason"]) for r in state_records(log)]
    rec = f.sim_record()
    modes = [e["text"] for e in sim_events(f) if e["kind"] == "mode"]
    brakes = sum(s == "BRAKING" for s, _ in states)
    print(f"FAULT link_flap: rc {rc}, {t1 - t0:.1f} s of flapping, {brakes} BRAKING, states "
          f"{states[:12]}..., sim modes {modes}, setpoint gap max (relay) "
          f"{f.relay.gap_max_ms(t0 + 1.0, t1 - 1.0):.0f} ms, collisions {rec['collisions']}, "
          f"truth clearance {rec['min_clearance_m']:.2f} m")
    assert rec["collisions"] == 0
    assert rc in (0, 4, 5), f.tail()


# ------------------------------------------------------------------ estimator freeze / NaN
@pytest.mark.slow
def test_odometry_freeze_then_nan_burst(tmp_path, timed):
    """The estimator hangs 3 s at sim second 10 (the same LOCAL_POSITION_NED / ODOMETRY
    repeated, timestamps and all), then sends NaN positions for 1 s at 22: brake, ask for
    hold, come back; neither the catch-up after the freeze nor the NaN gap is taken for an
    estimator reset, and the scans of the freeze (10 Hz) are not placed by the frozen
    position: the vehicle flies on meanwhile."""
    f = Flight(tmp_path, "px4", sim_args=("--odom-freeze", "10:3", "--nan-burst", "22:1"))
    rc = f.wait(180)
    s = check_clean_arrival(f, rc)
    log = f.flight_log()
    states = [(round(r["t"], 2), r["to_state"], r["reason"][:48]) for r in state_records(log)
              if r["to_state"] not in ("WAIT_DATA", "WAIT_ARMABLE", "ARMING", "TAKEOFF")]
    out = (tmp_path / "companion.out").read_text()
    modes = [(round(e["time_s"], 1), e["text"]) for e in sim_events(f) if e["kind"] == "mode"]
    print(f"FAULT odom_freeze_nan: states {states}, sim modes {modes}, rejected "
          f"{s['rejected']}, resets {out.count('estimator reset')}, gap max "
          f"{s['setpoint_gap_max_ms']:.0f} ms, flight {s['flight_time_s']:.1f} s")
    assert "HOLDING" in [st for _, st, _ in states]
    assert out.count("estimator reset") == 0
    assert s["rejected"].get("scan_without_pose", 0) >= 20
