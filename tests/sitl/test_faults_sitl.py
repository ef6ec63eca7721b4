"""Faults on real firmware for docs/faults.md (``make test-sitl``; skipped with the reason
when ../shared/sitl is absent).

GPS loss on ArduCopter SITL: the daemon flies forest_a through ``scp-sim proxy``; 3 s into
FLYING a ground station on SERIAL1 sets the SITL's GPS off with PARAM_SET (``SIM_GPS1_ENABLE``
0 in this 4.7.0-dev build, ``SIM_GPS_DISABLE`` 1 in releases before 4.6: the firmware's own
PARAM_VALUE answer says which name it has). What the EKF and the failsafes do is read from
the firmware's STATUSTEXT and HEARTBEAT; what the daemon does from its flight log: it must
brake (``position_invalid``) before the EKF failsafe takes the mode, then descend.

Where the vehicle really is after the GPS goes off comes from the SITL's own SIM_STATE (its
physics' latitude and longitude), not from the proxy's record: the proxy places the vehicle
(and casts its scans) where LOCAL_POSITION_NED says, and that estimate dead-reckons without a
GPS (on the ground it was seen "sliding" 0.8 m/s while the vehicle stood disarmed).
"""

from __future__ import annotations

import json
import math
import subprocess
import time

import numpy as np

from companion.cli.processes import free_udp_port, stop_process
from companion.link.modes import mode_name
from tests.sitl.harness import REPO, _daemon_argv, flight_states, proxy_argv, start_firmware


def _param_set(gcs, name: str, value: float, timeout_s: float = 3.0):
    """PARAM_SET and the firmware's PARAM_VALUE answer (None: no such parameter)."""
    from pymavlink import mavutil

    deadline = time.monotonic() + timeout_s
    gcs.mav.param_set_send(1, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    while time.monotonic() < deadline:
        m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if m is not None and m.param_id == name:
            return m
    return None


ARDUPILOT_EARTH_RADIUS_M = 6378100.0  # AP_Common/Location.cpp, its equirectangular NE


class _Truth:
    """SIM_STATE (the SITL's physics) and LOCAL_POSITION_NED (its EKF) on the GCS link; the
    true track in the EKF's frame, pinned to the estimate when the GPS goes off."""

    def __init__(self) -> None:
        self.sim: list[tuple[float, float, float]] = []  # (t, lat deg, lon deg)
        self.est: list[tuple[float, float, float]] = []  # (t, north m, east m)

    def take(self, m) -> None:
        t = time.monotonic()
        if m.get_type() == "SIM_STATE":
            self.sim.append((t, m.lat_int / 1e7, m.lon_int / 1e7))
        elif m.get_type() == "LOCAL_POSITION_NED":
            self.est.append((t, m.x, m.y))

    def track_ne_m(self, t_pin: float) -> np.ndarray:
        """(S, 2) true north / east after t_pin, in the EKF's frame as it was at t_pin."""
        sim = np.array(self.sim)
        est = np.array(self.est)
        i = int(np.searchsorted(sim[:, 0], t_pin))
        j = int(np.searchsorted(est[:, 0], t_pin))
        lat0, lon0 = sim[i, 1], sim[i, 2]
        rad = math.pi / 180.0 * ARDUPILOT_EARTH_RADIUS_M
        ne = np.stack([(sim[i:, 1] - lat0) * rad,
                       (sim[i:, 2] - lon0) * rad * math.cos(math.radians(lat0))], axis=1)
        return ne + est[j, 1:]


def _clearance_m(track_ne_m: np.ndarray, cylinders: list, radius_m: float) -> float:
    """Smallest gap between the vehicle's body and any trunk along the track (m)."""
    c = np.asarray(cylinders, dtype=float)  # (C, 3) north, east, radius
    d = np.linalg.norm(track_ne_m[:, None, :] - c[None, :, :2], axis=2) - c[None, :, 2]
    return float(d.min()) - radius_m


def test_gps_loss_on_arducopter(tmp_path):
    gcs_port = free_udp_port()
    firmware = start_firmware("arducopter", tmp_path, gcs_port=gcs_port)
    procs: list[subprocess.Popen] = []
    files = []
    truth = _Truth()
    watched = ["STATUSTEXT", "HEARTBEAT", "SIM_STATE", "LOCAL_POSITION_NED"]
    try:
        gcs = firmware.connect(firmware.gcs_url)
        daemon_port = free_udp_port()
        files.append((tmp_path / "proxy.log").open("w"))
        t_proxy = time.monotonic()  # the proxy's record clock starts a little after this
        procs.append(firmware.popen(
            proxy_argv("forest_a", firmware.url, daemon_port, tmp_path / "record.json"),
            cwd=REPO, stdout=files[-1], stderr=subprocess.STDOUT))
        files.append((tmp_path / "companion.err").open("w"))
        daemon = firmware.popen(_daemon_argv(tmp_path, "forest_a", daemon_port, 240.0),
                                cwd=REPO, stdout=subprocess.DEVNULL, stderr=files[-1])
        procs.append(daemon)
        deadline = time.monotonic() + 150.0
        while not any(r["to_state"] == "FLYING" for r in flight_states(tmp_path / "logs")):
            assert time.monotonic() < deadline and daemon.poll() is None, "never FLYING"
            gcs.recv_match(blocking=True, timeout=0.2)  # keep its socket drained
        t_flying = time.monotonic()
        from pymavlink import mavutil

        for msg_id in (mavutil.mavlink.MAVLINK_MSG_ID_SIM_STATE,
                       mavutil.mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                      msg_id, 50_000, 0, 0, 0, 0, 0)
        while time.monotonic() < t_flying + 3.0:
            m = gcs.recv_match(type=watched, blocking=True, timeout=0.2)
            if m is not None and m.get_type() in watched[2:]:
                truth.take(m)
        ans = _param_set(gcs, "SIM_GPS1_ENABLE", 0.0)
        name, value = "SIM_GPS1_ENABLE", 0.0
        if ans is None:
            name, value = "SIM_GPS_DISABLE", 1.0
            ans = _param_set(gcs, name, value)
        assert ans is not None and ans.param_value == value, "no GPS-off parameter answered"
        t_off = time.monotonic()
        texts, modes, last_mode = [], [], None
        while daemon.poll() is None and time.monotonic() < t_off + 60.0:
            m = gcs.recv_match(type=watched, blocking=True, timeout=0.2)
            if m is None or m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
                continue
            if m.get_type() in watched[2:]:
                truth.take(m)
                continue
            dt = round(time.monotonic() - t_off, 1)
            if m.get_type() == "STATUSTEXT":
                texts.append((dt, m.text))
            elif m.custom_mode != last_mode:
                last_mode = m.custom_mode
                modes.append((dt, mode_name("ardupilot", m.custom_mode)))
        rc = daemon.wait(60.0)
        t_end = time.monotonic()
        # the vehicle after the daemon: watch it 15 s more
        while time.monotonic() < t_end + 15.0:
            m = gcs.recv_match(type=watched, blocking=True, timeout=0.2)
            if m is None or m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
                continue
            if m.get_type() in watched[2:]:
                truth.take(m)
                continue
            dt = round(time.monotonic() - t_off, 1)
            if m.get_type() == "STATUSTEXT":
                texts.append((dt, m.text))
            elif m.custom_mode != last_mode:
                last_mode = m.custom_mode
                modes.append((dt, mode_name("ardupilot", m.custom_mode)))
        gcs.close()
    finally:
        for proc in reversed(procs):
            stop_process(proc)
        firmware.stop()
        for fh in files:
            fh.close()
    states = flight_states(tmp_path / "logs")
    t0 = next(r["t"] for r in states if r["to_state"] == "FLYING")
    # daemon log time -> seconds after GPS off (FLYING was seen within one 0.2 s poll)
    off_s = t0 + (t_off - t_flying)
    after = [(round(r["t"] - off_s, 1), r["to_state"], r["reason"][:70]) for r in states
             if r["t"] > t0]
    summary = json.loads((tmp_path / "summary.json").read_text())
    full = json.loads((tmp_path / "record.json").read_text())
    record = full["summary"]
    # the record judges the estimate's track: the vehicle's own until the GPS goes off
    collided = [c for c in full["collisions"] if c["time_s"] < t_off - t_proxy]
    assert truth.sim and truth.est, "no SIM_STATE / LOCAL_POSITION_NED on the GCS link"
    track = truth.track_ne_m(t_off)
    true_clearance = _clearance_m(track, full["world"]["cylinders"], record["vehicle_radius_m"])
    moved_m = float(np.linalg.norm(track[-1] - track[0]))
    print(f"FAULT gps_loss_arducopter: {name}={value:g} accepted; daemon rc {rc} "
          f"({summary.get('reason')}) {t_end - t_off:.1f} s after GPS off; daemon states "
          f"after FLYING {after}; firmware modes {modes}; STATUSTEXT {texts}; collisions "
          f"{record.get('collisions')} ({len(collided)} before GPS off), estimate's clearance "
          f"{record.get('min_clearance_m'):.2f} m; after GPS off by SIM_STATE: moved "
          f"{moved_m:.2f} m, true clearance {true_clearance:.2f} m")
    assert rc in (4, 5, 9, 10), summary  # the daemon left: pilot's / failsafe's mode, or down
    assert any(s == "BRAKING" and "position_invalid" in r for _, s, r in after), after
    assert any(s == "DESCENDING" for _, s, _ in after), after
    assert collided == [] and true_clearance > 0.0
