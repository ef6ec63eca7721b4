"""Start and stop real autopilot firmware on loopback: ArduCopter SITL and PX4 SITL (SIH).

The binaries live outside the project (``../shared/sitl`` or ``$SCP_SITL_DIR``, see its
README); nothing here copies them. Each run gets a fresh working directory, where the
firmware writes its parameters, logs and eeprom.

- ArduCopter: ``start-arducopter WORKDIR -I N --serial0 udpclient:127.0.0.1:PORT``: SERIAL0
  sends MAVLink to a UDP port of ours (so the firmware boots without waiting for a TCP client)
  and ``-I N`` moves its other ports, so several can run at once. Extra parameters go into a
  defaults file after the shared ``copter.parm``.
- PX4: its MAVLink ports are fixed (UDP 18570/14580 -> 14540 onboard, 14550 GCS) and it
  keeps a lock in /tmp, so each PX4 runs in a network namespace of its own (``unshare
  --net``, which needs root) and runs are sequential. A client joins the namespace through
  :meth:`Firmware.popen` (``nsenter``) or, for a socket of this process,
  :meth:`NetNamespace.enter`.
- PX4's parameters are set with its own shell client (``px4-param set``) once it runs; the
  default ``PX4_TEST_PARAMS`` give the simulated battery a lifetime longer than any test.
- PX4 starts its module commands (``px4-param`` ...) through links next to the binary, found
  on the PATH it builds from the directory it was started from. A copy of the SITL folder that
  turned those links into plain files cannot start; then a ``bin/`` of links to the same
  binary is made in the working directory and PX4 is started from there (same binary, same
  ``etc/``, same environment as ``start-px4``).
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import logging
import math
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

SITL_DIR_ENV = "SCP_SITL_DIR"
# The project's checkout sits next to the team's shared folder (../shared/sitl).
_REPO = Path(__file__).resolve().parents[2]
DEFAULT_SITL_DIRS = (_REPO.parent / "shared" / "sitl", Path.cwd().parent / "shared" / "sitl")
KINDS = ("px4", "arducopter")
PX4_ONBOARD_URL = "udpin:127.0.0.1:14540"
PX4_GCS_URL = "udpin:127.0.0.1:14550"
PX4_ENV = {"PX4_SYS_AUTOSTART": "10040", "PX4_SIMULATOR": "sihsim"}  # as start-px4 sets them
# SIH's simulated battery drains to 50 % in SIM_BAT_DRAIN (60 s), and PX4's remaining-flight-
# time failsafe (COM_FLTT_LOW_ACT) then ends sessions of a few minutes: a battery that lasts.
PX4_TEST_PARAMS = {"SIM_BAT_DRAIN": 100000.0}
STOP_GRACE_S = 5.0
_CLONE_NEWNET = 0x40000000
_SIOCGIFFLAGS, _SIOCSIFFLAGS, _IFF_UP = 0x8913, 0x8914, 0x1


class FirmwareError(RuntimeError):
    """The firmware cannot be found or started here; the message says why."""


def find_sitl_dir() -> Path | None:
    """The SITL folder: ``$SCP_SITL_DIR`` if set, else ``../shared/sitl`` beside the
    checkout or the working directory; None when there is none."""
    env = os.environ.get(SITL_DIR_ENV)
    candidates = [Path(env)] if env else list(DEFAULT_SITL_DIRS)
    for d in candidates:
        if (d / "start-arducopter").is_file() and (d / "start-px4").is_file():
            return d.resolve()
    return None


def missing_reason() -> str | None:
    """Why firmware runs cannot happen here (for a skip message), or None."""
    d = find_sitl_dir()
    if d is None:
        where = os.environ.get(SITL_DIR_ENV) or " or ".join(str(p) for p in DEFAULT_SITL_DIRS)
        return f"no SITL firmware folder at {where} (set {SITL_DIR_ENV})"
    if shutil.which("unshare") is None or shutil.which("nsenter") is None:
        return "unshare/nsenter (util-linux) not found: PX4 needs a network namespace"
    if os.geteuid() != 0:
        return "PX4 runs need a network namespace of their own: run as root"
    return None


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now (for ArduCopter's SERIAL0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _setns(fd: int) -> None:
    if hasattr(os, "setns"):
        os.setns(fd, _CLONE_NEWNET)
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.setns(fd, _CLONE_NEWNET) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"setns: {os.strerror(err)}")


class NetNamespace:
    """A fresh network namespace (loopback up) kept alive by a sleeping ``unshare`` child."""

    def __init__(self) -> None:
        try:
            self._holder = subprocess.Popen(["unshare", "--net", "--", "sleep", "infinity"],
                                            stdin=subprocess.DEVNULL)
        except OSError as exc:
            raise FirmwareError(f"cannot create a network namespace: {exc}") from exc
        self.path = f"/proc/{self._holder.pid}/ns/net"
        deadline = time.monotonic() + 5.0
        while os.readlink(self.path) == os.readlink("/proc/self/ns/net"):
            if self._holder.poll() is not None or time.monotonic() > deadline:
                raise FirmwareError("unshare --net failed (root is needed)")
            time.sleep(0.01)
        with self.enter(), socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            ifr = fcntl.ioctl(s, _SIOCGIFFLAGS, struct.pack("16sh", b"lo", 0))
            flags = struct.unpack("16sh", ifr[:18])[1]
            fcntl.ioctl(s, _SIOCSIFFLAGS, struct.pack("16sh", b"lo", flags | _IFF_UP))

    @property
    def prefix(self) -> list[str]:
        """Command prefix that runs a program inside this namespace."""
        return ["nsenter", f"--net={self.path}", "--"]

    @contextlib.contextmanager
    def enter(self) -> Iterator[None]:
        """Sockets created by this thread inside the block belong to the namespace (and stay
        there afterwards)."""
        own = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
        target = os.open(self.path, os.O_RDONLY)
        try:
            _setns(target)
            try:
                yield
            finally:
                _setns(own)
        finally:
            os.close(target)
            os.close(own)

    def close(self) -> None:
        stop_process(self._holder, 1.0)


def stop_process(proc: subprocess.Popen, grace_s: float = STOP_GRACE_S) -> None:
    """SIGINT, then SIGKILL after grace_s (how the SITL README says to stop firmware)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@dataclass
class Firmware:
    """One running firmware. ``url`` is the pymavlink URL a client opens to talk to it
    (inside ``netns`` when there is one)."""

    kind: str
    url: str
    workdir: Path
    proc: subprocess.Popen
    netns: NetNamespace | None = None
    _log: Any = field(default=None, repr=False)
    gcs_url: str | None = None  # a second link for a ground station (PX4: its port 14550)

    def popen(self, argv: list[str], **kwargs: Any) -> subprocess.Popen:
        """Start a process that talks to the firmware (inside its namespace)."""
        prefix = self.netns.prefix if self.netns is not None else []
        return subprocess.Popen([*prefix, *argv], **kwargs)

    @contextlib.contextmanager
    def sockets(self) -> Iterator[None]:
        """Sockets this thread opens inside the block can reach the firmware."""
        if self.netns is None:
            yield
        else:
            with self.netns.enter():
                yield

    def connect(self, url: str | None = None, sysid: int = 245, compid: int = 190) -> Any:
        """A pymavlink connection to the firmware (default: its ``url``)."""
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        with self.sockets():
            conn = mavutil.mavlink_connection(url or self.url, source_system=sysid,
                                              source_component=compid,
                                              dialect="ardupilotmega")
        conn.mav.robust_parsing = True
        return conn

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_text(self) -> str:
        path = self.workdir / "firmware.log"
        return path.read_text(errors="replace") if path.is_file() else ""

    def stop(self) -> None:
        stop_process(self.proc)
        if self._log is not None:
            self._log.close()
        if self.netns is not None:
            self.netns.close()

    def __enter__(self) -> Firmware:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _sitl_dir(sitl_dir: Path | None) -> Path:
    d = sitl_dir or find_sitl_dir()
    if d is None:
        raise FirmwareError(missing_reason() or "no SITL folder")
    return Path(d)


def _px4_command(sitl: Path, workdir: Path) -> tuple[list[str], Path]:
    """start-px4, or the same start through a bin/ of links when the shared links are broken;
    and the directory of the px4-* client commands."""
    bin_dir = sitl / "px4" / "bin"
    probe = bin_dir / "px4-param"
    if probe.is_symlink() or os.access(probe, os.X_OK):
        return [str(sitl / "start-px4"), str(workdir)], bin_dir
    links = workdir / "bin"
    links.mkdir(parents=True, exist_ok=True)
    (links / "px4").symlink_to(bin_dir / "px4")
    for f in bin_dir.glob("px4-*"):
        target = f if f.suffix == ".sh" else Path("px4")
        (links / f.name).symlink_to(target)
    return [str(links / "px4"), "-d", "-w", str(workdir), str(sitl / "px4" / "etc")], links


def _px4_param_set(client_dir: Path, name: str, value: float, proc: subprocess.Popen,
                   timeout_s: float = 20.0) -> None:
    """``px4-param set NAME VALUE`` through PX4's shell client, retried while PX4 starts. PX4
    prints ``curr: ... -> new: ...`` only for a change, nothing (rc 0) when the parameter
    already holds the value (measured on its SITL), so silence is checked with ``show``."""
    deadline = time.monotonic() + timeout_s
    while True:
        out = subprocess.run([str(client_dir / "px4-param"), "set", name, f"{value:g}"],
                             capture_output=True, text=True, timeout=10.0)
        if out.returncode == 0 and ("new:" in out.stdout or _px4_holds(client_dir, name, value)):
            return
        if proc.poll() is not None or time.monotonic() > deadline:
            raise FirmwareError(f"PX4 parameter {name} not set: {out.stdout}{out.stderr}")
        time.sleep(0.2)


def _px4_holds(client_dir: Path, name: str, value: float) -> bool:
    """True when PX4 shows ``name`` at ``value`` (to the 4 decimals it prints)."""
    shown = _px4_param_value(client_dir, name)
    return shown is not None and math.isclose(shown, value, rel_tol=1e-6, abs_tol=5e-5)


def _px4_param_value(client_dir: Path, name: str) -> float | None:
    """The value ``px4-param show NAME`` prints (``x * NAME [51,1455] : 100000.0000``), or
    None when it prints none."""
    out = subprocess.run([str(client_dir / "px4-param"), "show", name], capture_output=True,
                         text=True, timeout=10.0)
    found = re.search(rf"\b{re.escape(name)} \[[^]]*\] : (\S+)", out.stdout)
    try:
        return float(found.group(1)) if found else None
    except ValueError:
        return None


def start_px4(workdir: Path, sitl_dir: Path | None = None,
              params: Mapping[str, float] | None = None) -> Firmware:
    """PX4 SITL (SIH quadcopter) in a namespace of its own; MAVLink at PX4_ONBOARD_URL.
    params (default PX4_TEST_PARAMS) are set once PX4 runs."""
    sitl = _sitl_dir(sitl_dir)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    netns = NetNamespace()
    out = (workdir / "firmware.log").open("w")
    command, client_dir = _px4_command(sitl, workdir)
    try:
        proc = subprocess.Popen([*netns.prefix, *command], cwd=workdir,
                                env={**os.environ, **PX4_ENV}, stdin=subprocess.DEVNULL,
                                stdout=out, stderr=subprocess.STDOUT)
    except OSError as exc:
        netns.close()
        out.close()
        raise FirmwareError(f"cannot start PX4: {exc}") from exc
    firmware = Firmware("px4", PX4_ONBOARD_URL, workdir, proc, netns, out, gcs_url=PX4_GCS_URL)
    try:
        for name, value in (PX4_TEST_PARAMS if params is None else params).items():
            _px4_param_set(client_dir, name, value, proc)
    except (FirmwareError, OSError, subprocess.TimeoutExpired) as exc:
        firmware.stop()
        raise FirmwareError(f"PX4 did not take its parameters: {exc}") from exc
    log.info("px4 started pid=%d workdir=%s netns=%s", proc.pid, workdir, netns.path)
    return firmware


def start_arducopter(workdir: Path, port: int, instance: int = 0,
                     params: Mapping[str, float] | None = None,
                     sitl_dir: Path | None = None, gcs_port: int | None = None,
                     serial_ports: Mapping[int, int] | None = None) -> Firmware:
    """ArduCopter SITL sending to udp 127.0.0.1:port (listen with udpin there); params are
    written to a defaults file loaded after copter.parm. gcs_port: SERIAL1 (MAVLink 2 in
    SITL) sends to that port too, a second link for a ground station (``gcs_url``).
    serial_ports: more links, {serial number: UDP port} (SERIAL2 is MAVLink 2 in SITL too;
    serial n is MAVLink channel n when 0..n all carry MAVLink)."""
    sitl = _sitl_dir(sitl_dir)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    argv = [str(sitl / "start-arducopter"), str(workdir), f"-I{instance}",
            "--serial0", f"udpclient:127.0.0.1:{port}"]
    if gcs_port is not None:
        argv += ["--serial1", f"udpclient:127.0.0.1:{gcs_port}"]
    for serial, udp_port in (serial_ports or {}).items():
        argv += [f"--serial{serial}", f"udpclient:127.0.0.1:{udp_port}"]
    if params:
        extra = workdir / "extra.parm"
        extra.write_text("".join(f"{k} {v}\n" for k, v in params.items()))
        argv += ["--defaults", f"{sitl / 'ardupilot' / 'copter.parm'},{extra}"]
    out = (workdir / "firmware.log").open("w")
    try:
        proc = subprocess.Popen(argv, cwd=workdir, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT)
    except OSError as exc:
        out.close()
        raise FirmwareError(f"cannot start ArduCopter: {exc}") from exc
    log.info("arducopter started pid=%d workdir=%s port=%d instance=%d", proc.pid, workdir,
             port, instance)
    firmware = Firmware("arducopter", f"udpin:127.0.0.1:{port}", workdir, proc, None, out)
    firmware.gcs_url = None if gcs_port is None else f"udpin:127.0.0.1:{gcs_port}"
    return firmware
