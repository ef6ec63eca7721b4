"""A waypoint mission on real firmware, with a script as the ground station on the
firmware's second link (PX4 UDP 14550, ArduCopter SERIAL1):

- ``autopilot``: the script uploads three NAV_WAYPOINTs (forest_a's, in lat/lon about the
  firmware's HOME_POSITION, with the firmware's projection) and the daemon flies them with
  ``mission.source: autopilot``;
- ``file``: configs/sim_waypoints.yaml's mission (local, lat/lon, local NED) given as --goal,
  its lat/lon waypoint placed about this firmware's home.

Meanwhile the script records every STATUSTEXT (the daemon's come as component 196, routed
by the firmware) and GLOBAL_POSITION_INT beside LOCAL_POSITION_NED, which measures how far
the daemon's projection of a lat/lon point lands from the firmware's own (``projection``).

    python -m tests.sitl.mission_flight {autopilot|file} {px4|arducopter} [OUT_DIR]
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.cli.processes import free_udp_port, stop_process
from companion.mission.geo import project_ne_m, unproject_deg
from sim_bridge.sitl import mission_client
from tests.sitl.harness import (
    BIN,
    REPO,
    SitlFlight,
    _result,
    _wait,
    proxy_argv,
    start_firmware,
)

WORLD = "forest_a"
POINTS = [(4.5, 2.2, 1.5), (11.0, -1.5, 2.0), (18.0, 0.0, 1.5)]  # north, east, alt (m)
PROJECTION = {"px4": "aeqd", "arducopter": "equirect"}


@dataclass
class GroundStation:
    """The script's link to the firmware: what it heard while the daemon flew."""

    conn: Any
    texts: list[tuple[float, int, str]] = field(default_factory=list)  # (t, compid, text)
    pairs: list[tuple[float, float, float, float]] = field(default_factory=list)
    _local: Any = None
    _stop: threading.Event = field(default_factory=threading.Event)

    def listen(self) -> None:
        """Until stop(): STATUSTEXT, and (lat, lon, north, east) pairs at ~10 Hz."""
        last = 0.0
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "STATUSTEXT":
                self.texts.append((time.monotonic(), msg.get_srcComponent(), msg.text))
            elif kind == "LOCAL_POSITION_NED":
                self._local = msg
            elif (kind == "GLOBAL_POSITION_INT" and self._local is not None
                  and time.monotonic() - last > 0.1):
                last = time.monotonic()
                self.pairs.append((msg.lat / 1e7, msg.lon / 1e7, self._local.x, self._local.y))

    def stop(self) -> None:
        self._stop.set()


def _home(conn: Any, sysid: int, timeout_s: float = 90.0) -> Any:
    """HOME_POSITION, asked for every second (ArduCopter has one once its EKF origin is set)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.command_long_send(sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                   mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
        msg = conn.recv_match(type="HOME_POSITION", blocking=True, timeout=1.0)
        if msg is not None and msg.latitude != 0:
            return msg
    raise AssertionError("no HOME_POSITION on the ground station's link")


def _config(tmp: Path, source: str) -> Path:
    data = yaml.safe_load((REPO / "configs" / "sim.yaml").read_text())
    data.pop("goal", None)
    data["mission"] = {"acceptance_radius_m": 0.8}
    if source == "autopilot":
        data["mission"]["source"] = "autopilot"
    data.setdefault("rates", {})["gcs_hz"] = 1.0
    path = tmp / "mission.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@dataclass
class MissionFlight:
    flight: SitlFlight
    texts: list[str]  # the daemon's STATUSTEXT lines, as the ground station saw them
    home: dict[str, float]  # HOME_POSITION as the ground station read it
    upload: dict[str, Any] | None
    projection_m: dict[str, Any]  # |daemon's projection - firmware's local NED|, per anchor


def _projection_error(pairs: list, lat0: float, lon0: float, x0: float, y0: float,
                      kind: str) -> dict[str, float]:
    """The firmware's GLOBAL_POSITION_INT projected as the daemon projects a lat/lon waypoint
    (about a reference: lat0/lon0 at local x0/y0), against its LOCAL_POSITION_NED."""
    if not pairs:
        return {}
    ne = np.array([project_ne_m(lat, lon, lat0, lon0, PROJECTION[kind])
                   for lat, lon, _, _ in pairs])  # (S, 2) the daemon's placement
    off = ne + np.array([x0, y0]) - np.array([p[2:] for p in pairs])  # (S, 2) minus local
    err = np.hypot(off[:, 0], off[:, 1])
    return {"samples": len(err), "median_m": round(float(np.median(err)), 3),
            "max_m": round(float(np.max(err)), 3),
            "mean_offset_ne_m": np.round(off.mean(axis=0), 3).tolist()}


def _origin(conn: Any, sysid: int) -> Any | None:
    """GPS_GLOBAL_ORIGIN (the EKF origin the firmware projects about), None if not given."""
    conn.mav.command_long_send(sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                               mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 0, 0, 0, 0, 0, 0)
    return conn.recv_match(type="GPS_GLOBAL_ORIGIN", blocking=True, timeout=2.0)


def fly_mission(source: str, kind: str, tmp: Path, timeout_s: float = 150.0,
                guid_timeout_s: float | None = 1.0) -> MissionFlight:
    """Boot the firmware, upload (autopilot) or place (file) the mission, fly it through
    forest_a via scp-sim proxy, return what the daemon and the ground station saw."""
    tmp.mkdir(parents=True, exist_ok=True)
    firmware = start_firmware(kind, tmp, guid_timeout_s if kind == "arducopter" else None,
                              gcs_port=free_udp_port())
    procs: list[subprocess.Popen] = []
    logs = []
    gcs = None
    listener = None
    try:
        conn = firmware.connect(firmware.gcs_url, sysid=255, compid=190)
        hb = conn.wait_heartbeat(timeout=60)
        assert hb is not None, "no HEARTBEAT on the ground station's link"
        sysid = hb.get_srcSystem()
        home = _home(conn, sysid)
        origin = _origin(conn, sysid)
        lat0, lon0 = home.latitude / 1e7, home.longitude / 1e7
        proj = PROJECTION[kind]
        upload = None
        goals: list[str] = []
        if source == "autopilot":
            # forest_a's points are local NED; a lat/lon offset is measured from home
            items = mission_client.waypoint_items(
                [(n - home.x, e - home.y, a) for n, e, a in POINTS], lat0, lon0, proj,
                radius_m=0.8, home_item=kind == "arducopter")
            up = mission_client.upload(conn, sysid, 1, items)
            assert up.result == mavlink.MAV_MISSION_ACCEPTED, up
            upload = {"result": up.result, "duration_s": round(up.duration_s, 3),
                      "requests": up.requests, "texts": up.texts}
        else:
            lat, lon = unproject_deg(11.0 - home.x, -1.5 - home.y, lat0, lon0, proj)
            goals = ["--goal", "4.5,2.2,1.5", "--goal", f"latlon:{lat:.7f},{lon:.7f},2",
                     "--goal", "18,0,1.5"]
        if kind == "arducopter":  # Copter streams nothing unasked, on any link
            for msg_id in (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                           mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
                conn.mav.command_long_send(sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                           msg_id, 1e5, 0, 0, 0, 0, 0)
        gcs = GroundStation(conn)
        listener = threading.Thread(target=gcs.listen, daemon=True)
        listener.start()
        port = free_udp_port()
        logs.append((tmp / "proxy.log").open("w"))
        procs.append(firmware.popen(
            proxy_argv(WORLD, firmware.url, port, tmp / "record.json"),
            cwd=REPO, stdout=logs[-1], stderr=subprocess.STDOUT))
        logs.append((tmp / "companion.err").open("w"))
        daemon = firmware.popen(
            [str(BIN / "scp-companion"), "run", "--config",
             str(_config(tmp, source)),
             "--connect", f"udpin:127.0.0.1:{port}", *goals, "--log-dir", str(tmp / "logs"),
             "--summary-json", str(tmp / "summary.json"), "--timeout-s", str(timeout_s)],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=logs[-1])
        procs.append(daemon)
        rc = _wait(daemon, timeout_s)
        time.sleep(1.0)  # the last STATUSTEXT ("scp: exit reached") on its way
    finally:
        if gcs is not None:
            gcs.stop()
        if listener is not None:
            listener.join(2.0)
        for proc in reversed(procs):
            stop_process(proc)
        firmware.stop()
        for f in logs:
            f.close()
    flight = _result(kind, "sitl", WORLD, rc, tmp)
    ours = [text for _, compid, text in gcs.texts if compid == 196]
    return MissionFlight(flight, ours, {"lat_deg": lat0, "lon_deg": lon0, "x": home.x,
                                        "y": home.y, "z": home.z,
                                        "alt_amsl_m": home.altitude / 1e3},
                         upload, {
                             "about_home": _projection_error(gcs.pairs, lat0, lon0, home.x,
                                                             home.y, kind),
                             "about_origin": None if origin is None else _projection_error(
                                 gcs.pairs, origin.latitude / 1e7, origin.longitude / 1e7,
                                 0.0, 0.0, kind),
                             "origin": None if origin is None else
                             [origin.latitude / 1e7, origin.longitude / 1e7]})


def main(argv: list[str]) -> int:
    source, kind = argv[0], argv[1]
    out = Path(argv[2] if len(argv) > 2 else f"sitl-results/mission-{source}-{kind}")
    t0 = time.monotonic()
    m = fly_mission(source, kind, out)
    report = {"wall_s": round(time.monotonic() - t0, 1), **m.flight.row(),
              "waypoints_reached": m.flight.summary.get("waypoints_reached"),
              "home": m.home, "upload": m.upload, "projection": m.projection_m,
              "texts": m.texts}
    print(json.dumps(report, indent=1))
    return 0 if m.flight.rc == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
