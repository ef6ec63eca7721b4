"""Download the mission the pilot uploaded to the autopilot (``mission.source: autopilot``).

The client side of the MAVLink mission protocol (mavlink.io/en/services/mission.html),
through the link (``send_mission``) and its events (MissionCount, MissionItem, MissionAck):

    MISSION_REQUEST_LIST  ->  MISSION_COUNT n
    MISSION_REQUEST_INT i ->  MISSION_ITEM_INT i       for i = 0 .. n-1
    MISSION_ACK ACCEPTED  ->                           (the autopilot's transfer ends)

Each request is sent again after ``timeout_s`` up to ``retries`` times; then the download
fails and a MISSION_ACK OPERATION_CANCELLED frees the autopilot (PX4 otherwise holds the
transfer for its 5 s protocol timeout). A MISSION_COUNT above ``max_items`` is refused
before any item is asked for (PX4 SITL accepts an upload of 60 000 items, measured), an error
MISSION_ACK from the autopilot ends the download; nothing here raises for bad input.

:class:`MissionWatch` decides when to download: at start, and again when MISSION_CURRENT
announces another mission. Measured on the SITL firmware (docs/firmware-differences.md):
PX4 sends MISSION_CURRENT at ~1 Hz on every link and at once after an upload, with ``total``
and the mission's CRC32 ``mission_id``, new on every upload; ArduCopter sends it only when
asked (the link asks), ``total`` without home and no ``mission_id``, so a re-upload of as
many items is not announced at all: on ArduPilot the mission is also downloaded again every
``poll_s``. MISSION_ACK and "Flight plan received" go to the uploader's link only (both).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from companion.link import events as ev

log = logging.getLogger(__name__)

MAV_MISSION_ACCEPTED = 0
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_OPERATION_CANCELLED = 15
MAV_MISSION_TYPE_MISSION = 0
PX4_EMPTY_TOTAL = 65535  # PX4's MISSION_CURRENT total of an empty mission


@dataclass(frozen=True)
class DownloadParams:
    """Timing and limits of one download."""

    timeout_s: float = 1.0  # per request; both firmwares answer in ~20 ms on loopback
    retries: int = 5
    max_items: int = 500


class MissionDownload:
    """One download. ``done`` once ``items`` (in seq order) or ``error`` is set."""

    def __init__(self, link: object, now_s: float, params: DownloadParams = DownloadParams()
                 ) -> None:
        self.link = link
        self.params = params
        self.started_s = now_s
        self.finished_s: float | None = None
        self.count: int | None = None
        self.items: list[ev.MissionItem] | None = None
        self.error: str | None = None
        self._got: list[ev.MissionItem] = []
        self._tries = 0
        self._send(now_s)

    @property
    def done(self) -> bool:
        return self.items is not None or self.error is not None

    @property
    def duration_s(self) -> float:
        return math.nan if self.finished_s is None else self.finished_s - self.started_s

    def _send(self, now_s: float) -> None:
        self._sent_s = now_s
        self._tries += 1
        if self.count is None:
            self.link.send_mission("request_list")
        else:
            self.link.send_mission("request_int", seq=len(self._got))

    def _finish(self, now_s: float, error: str | None = None, ack: int | None = None) -> None:
        self.finished_s = now_s
        if ack is not None:
            self.link.send_mission("ack", result=ack)
        if error is None:
            self.items = list(self._got)
        else:
            self.error = error

    def handle(self, event: object, now_s: float) -> None:
        """Take a MissionCount / MissionItem / MissionAck (others and strays are ignored)."""
        if self.done or getattr(event, "mission_type", 0) != MAV_MISSION_TYPE_MISSION:
            return
        if isinstance(event, ev.MissionCount) and self.count is None:
            if event.count > self.params.max_items:
                self._finish(now_s, f"MISSION_COUNT {event.count} is more than "
                             f"{self.params.max_items} items", MAV_MISSION_NO_SPACE)
                return
            self.count = event.count
            if self.count == 0:
                self._finish(now_s, ack=MAV_MISSION_ACCEPTED)
                return
            self._tries = 0
            self._send(now_s)
        elif isinstance(event, ev.MissionItem) and self.count is not None:
            if event.seq != len(self._got):  # a duplicate or out of order: ask again later
                return
            self._got.append(event)
            if len(self._got) == self.count:
                self._finish(now_s, ack=MAV_MISSION_ACCEPTED)
                return
            self._tries = 0
            self._send(now_s)
        elif isinstance(event, ev.MissionAck) and event.result != MAV_MISSION_ACCEPTED:
            where = "the count" if self.count is None else f"item {len(self._got)}"
            self._finish(now_s, f"autopilot ended the download at {where}: "
                         f"{event.result_name.removeprefix('MAV_MISSION_')}")

    def tick(self, now_s: float) -> None:
        """Resend the pending request after timeout_s; give up after retries."""
        if self.done or now_s - self._sent_s < self.params.timeout_s:
            return
        if self._tries > self.params.retries:
            what = "MISSION_COUNT" if self.count is None else f"item {len(self._got)}"
            self._finish(now_s, f"no {what} after {self._tries} requests "
                         f"({self.params.timeout_s:g} s each)", MAV_MISSION_OPERATION_CANCELLED)
            return
        self._send(now_s)


def _key(it: ev.MissionItem) -> tuple:
    """What makes two items the same (NaN params, PX4's "unchanged" yaw, compare equal)."""
    params = tuple(None if math.isnan(p) else p for p in it.params)
    return it.seq, it.frame, it.command, params, it.x, it.y, it.z


def _same(a: list[ev.MissionItem] | None, b: list[ev.MissionItem]) -> bool:
    return a is not None and [_key(i) for i in a] == [_key(i) for i in b]


class MissionWatch:
    """When to download the autopilot's mission, and which result is new.

    ``tick`` returns the items of a completed download whose content differs from the last
    one returned (the first always counts), else None; ``last_error`` holds a failed one."""

    def __init__(self, link: object, poll_s: float | None,
                 params: DownloadParams = DownloadParams()) -> None:
        self.link = link
        self.poll_s = poll_s  # ArduPilot: download again this often (None: never)
        self.params = params
        self.download: MissionDownload | None = None
        self.items: list[ev.MissionItem] | None = None  # the newest mission returned
        self.last_error: str | None = None
        self.downloads = 0
        self._want = True
        self._announced: tuple[int, int | None] | None = None
        self._next_poll_s = math.inf

    def handle(self, event: object, now_s: float) -> None:
        """MISSION_CURRENT marks a new mission when (total, mission_id) changes; the rest
        goes to the running download."""
        if isinstance(event, ev.MissionCurrent):
            key = (event.total, event.mission_id)
            if self._announced is not None and key != self._announced:
                log.warning("autopilot announces another mission total=%d mission_id=%s "
                            "(was %s)", event.total, event.mission_id, self._announced)
                self._want = True
            self._announced = key
        elif self.download is not None:
            self.download.handle(event, now_s)

    def tick(self, now_s: float, can_send: bool = True) -> list[ev.MissionItem] | None:
        """Start a download when one is due (and can_send), advance the running one."""
        d = self.download
        if d is None:
            if can_send and (self._want or now_s >= self._next_poll_s):
                self._want = False
                self.download = MissionDownload(self.link, now_s, self.params)
                self.downloads += 1
            return None
        d.tick(now_s)
        if not d.done:
            return None
        self.download = None
        self._next_poll_s = math.inf if self.poll_s is None else now_s + self.poll_s
        if d.error is not None:
            self.last_error = d.error
            log.error("mission download failed after %.2f s: %s", d.duration_s, d.error)
            return None
        assert d.items is not None
        self.last_error = None
        if _same(self.items, d.items):
            log.debug("mission download: unchanged (%d items, %.3f s)", len(d.items),
                      d.duration_s)
            return None
        log.warning("mission downloaded items=%d duration_s=%.3f", len(d.items), d.duration_s)
        self.items = d.items
        return d.items
