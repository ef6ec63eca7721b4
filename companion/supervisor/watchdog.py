"""systemd notification (sd_notify) over $NOTIFY_SOCKET with the stdlib socket module.

The control loop calls :meth:`SystemdNotifier.watchdog` every tick; with ``WatchdogSec`` set
in the unit, systemd restarts the daemon when the loop hangs (e.g. a stuck planner call that
blocks the loop). Without ``NOTIFY_SOCKET`` (not under systemd) every call is a no-op.
"""

from __future__ import annotations

import logging
import os
import socket

log = logging.getLogger(__name__)


class SystemdNotifier:
    """Sends READY=1, WATCHDOG=1, STATUS=..., STOPPING=1 datagrams to systemd."""

    def __init__(self, socket_path: str | None = None, min_interval_s: float = 0.5) -> None:
        path = socket_path if socket_path is not None else os.environ.get("NOTIFY_SOCKET")
        self._addr: str | None = None
        self._sock: socket.socket | None = None
        self._min_interval_s = min_interval_s
        self._last_watchdog_s = -float("inf")
        if not path:
            return
        # "@name" is an abstract-namespace socket: leading NUL byte
        self._addr = "\0" + path[1:] if path.startswith("@") else path
        try:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        except OSError as exc:
            log.warning("sd_notify disabled error=%s", exc)
            self._sock = None

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, message: str) -> bool:
        """Send one notification; False (and a debug log) when it could not be delivered."""
        if self._sock is None or self._addr is None:
            return False
        try:
            self._sock.sendto(message.encode("utf-8"), self._addr)
        except OSError as exc:
            log.debug("sd_notify failed message=%r error=%s", message, exc)
            return False
        return True

    def ready(self, status: str = "") -> None:
        self.notify("READY=1" + (f"\nSTATUS={status}" if status else ""))

    def watchdog(self, now_s: float) -> None:
        """Feed the watchdog, at most once per min_interval_s (called every loop tick)."""
        if now_s - self._last_watchdog_s >= self._min_interval_s:
            self._last_watchdog_s = now_s
            self.notify("WATCHDOG=1")

    def status(self, text: str) -> None:
        self.notify(f"STATUS={text}")

    def stopping(self) -> None:
        self.notify("STOPPING=1")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
