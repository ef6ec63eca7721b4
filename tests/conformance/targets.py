"""The autopilots the conformance suite talks to: real firmware (SITL from ../shared/sitl)
and the matching scp-sim personality, behind one small interface.

A target owns its process(es) and one ``AutopilotClient`` on the autopilot's companion link;
``gcs_url`` is a second link (PX4's GCS port 14550, scp-sim's ``--gcs``) for another client
such as MAVSDK, started with ``popen`` so that it shares the firmware's network namespace.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from sim_bridge.physics import vehicles
from sim_bridge.physics.vehicle import VehicleParams
from sim_bridge.sitl import firmware as fw
from sim_bridge.sitl.client import AutopilotClient

REPO = Path(__file__).resolve().parents[2]
PERSONALITY = {"px4": "px4", "arducopter": "ardupilot"}
EMPTY_WORLD = """name: empty
cylinders: []
start: [0.0, 0.0, 2.5]
goal: [18.0, 0.0, 2.5]
"""


@dataclass
class Target:
    """One autopilot under test."""

    name: str
    kind: str  # personality: "px4" | "ardupilot"
    is_firmware: bool
    client: AutopilotClient
    gcs_url: str | None
    popen: Callable[..., subprocess.Popen]
    vehicle: VehicleParams  # the stand-in's fitted set for this kind
    _stop: Callable[[], None] = field(repr=False, default=lambda: None)
    connect_gcs: Callable[[], Any] | None = field(repr=False, default=None)  # a GCS link
    notes: dict[str, Any] = field(default_factory=dict)  # what one scenario leaves the next

    def stop(self) -> None:
        self._stop()


def _udp_client(url: str) -> Any:
    conn = mavutil.mavlink_connection(url, source_system=245, source_component=190,
                                      dialect="ardupilotmega")
    conn.mav.robust_parsing = True
    return conn


def start_firmware(kind: str, workdir: Path) -> Target:
    if kind == "px4":
        f = fw.start_px4(workdir)
    else:
        f = fw.start_arducopter(workdir, port=fw.free_udp_port(), instance=11,
                                gcs_port=fw.free_udp_port())
    client = AutopilotClient(f.connect())
    return Target(f"{kind}-firmware", PERSONALITY[kind], True, client, f.gcs_url, f.popen,
                  vehicles.BY_NAME[PERSONALITY[kind]], f.stop,
                  connect_gcs=lambda: f.connect(f.gcs_url, sysid=255, compid=190))


def start_stand_in(kind: str, workdir: Path) -> Target:
    """scp-sim with the personality's defaults (firmware-like boot time and vehicle)."""
    personality = PERSONALITY[kind]
    world = workdir / "empty.yaml"
    world.write_text(EMPTY_WORLD)
    port, gcs_port = fw.free_udp_port(), fw.free_udp_port()
    conn = _udp_client(f"udpin:127.0.0.1:{port}")
    log = (workdir / "scp-sim.log").open("w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge.cli", "--world", str(world), "--autopilot",
         personality, "--connect", f"udpout:127.0.0.1:{port}", "--gcs",
         f"udpout:127.0.0.1:{gcs_port}", "--log-level", "WARNING"],
        cwd=REPO, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))

    def stop() -> None:
        fw.stop_process(proc)
        log.close()
        conn.close()

    gcs_url = f"udpin:127.0.0.1:{gcs_port}"

    def connect_gcs() -> Any:
        gcs = mavutil.mavlink_connection(gcs_url, source_system=255, source_component=190,
                                         dialect="ardupilotmega")
        gcs.mav.robust_parsing = True
        return gcs

    return Target(f"{personality}-scp-sim", personality, False, AutopilotClient(conn),
                  gcs_url, subprocess.Popen, vehicles.BY_NAME[personality], stop,
                  connect_gcs=connect_gcs)
