"""Helpers for the scp-sim integration tests (no tests here): run scp-sim as a subprocess on
loopback ports from the OS, and talk to it with pymavlink."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from companion.cli.processes import free_udp_port as free_udp_port  # the tests import it here

ROOT = Path(__file__).resolve().parents[2]


def client(port: int, sysid: int = 1, compid: int = 196) -> Any:
    """A pymavlink endpoint listening on 127.0.0.1:port (scp-sim connects with udpout)."""
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=sysid,
                                      source_component=compid, dialect="ardupilotmega")
    conn.mav.robust_parsing = True
    return conn


class SimProcess:
    """scp-sim in a subprocess; stderr goes to a file so tests can read the log lines."""

    def __init__(self, args: list[str], log_path: Path) -> None:
        self.log_path = log_path
        self._log = log_path.open("w")
        self.proc = subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", *args],
                                     cwd=ROOT, stdout=self._log, stderr=subprocess.STDOUT)

    def log_text(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig: int = signal.SIGTERM) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def __enter__(self) -> SimProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def wait_msg(conn: Any, kind: str | list[str], timeout_s: float = 5.0,
             cond: Callable[[Any], bool] | None = None) -> Any:
    """Next message of kind satisfying cond, or AssertionError after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.1)
        if m is not None and (cond is None or cond(m)):
            return m
    raise AssertionError(f"no {kind} within {timeout_s} s")


def command(conn: Any, cmd: int, *params: float, target: int = 1, timeout_s: float = 3.0) -> Any:
    """Send COMMAND_LONG and return its COMMAND_ACK."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(target, 1, cmd, 0, *p)
    return wait_msg(conn, "COMMAND_ACK", timeout_s, lambda m: m.command == cmd)


def drain(conn: Any) -> None:
    """Discard everything already received (so the next wait_msg sees fresh data)."""
    while conn.recv_match(blocking=False) is not None:
        pass
