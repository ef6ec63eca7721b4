"""Flight logs, written as the flight goes: JSON lines (everything) or a flat CSV.

JSON lines (``FlightLog``): every record has ``t`` (seconds since the log was opened,
monotonic) and ``kind``: ``start`` (resolved config), ``goal``, ``waypoint`` (the current
waypoint changed: start / next / return), ``mission`` (lat/lon waypoints placed from
HOME_POSITION), ``state`` (supervisor transitions), ``setpoint``, ``odometry``, ``scan``
(hit points in local NED and the nearest raw hit, throttled), ``plan`` (planner stats),
``summary`` (the end-of-flight summary). Arrays become lists.

CSV (``CsvFlightLog``): the same ``write`` calls, folded into one row per odometry record
(throttled) with the newest values of everything else: ``CSV_COLUMNS``. Scan points, plans
and the config do not fit a flat row; use JSON lines when you need them.

Both write whole lines straight to the kernel and rotate past a size limit (``_LogFile``).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Self

import numpy as np

log = logging.getLogger(__name__)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


class _LogFile:
    """The file of a flight log: whole lines only, bounded in size.

    Each record goes to the kernel as one ``os.write`` of a complete line on an O_APPEND
    descriptor (no user-space buffer), so a SIGKILL leaves every line that was written whole.
    Past ``max_bytes`` the file is rotated (``flight-X.jsonl`` -> ``flight-X.1.jsonl`` ...,
    ``max_files`` in all, the oldest deleted). A failed write (disk full) stops the log,
    logged once and counted in ``write_errors``; the flight goes on without it.
    """

    path: Path
    _fd: int | None = None
    max_bytes: int = 0  # 0: no limit
    max_files: int = 1
    write_errors: int = 0
    rotations: int = 0
    _size: int = 0

    def _open(self, path: Path, max_bytes: int, max_files: int) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.max_bytes, self.max_files = int(max_bytes), max(1, int(max_files))
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)
        self._size = 0

    def _write_line(self, line: str) -> bool:
        if self._fd is None:
            return False
        data = line.encode("utf-8")
        if self.max_bytes and self._size and self._size + len(data) > self.max_bytes:
            self._rotate()
            if self._fd is None:
                return False
        try:
            os.write(self._fd, data)
        except OSError as exc:
            self.write_errors += 1
            log.error("flight log stopped: cannot write %s: %s", self.path, exc)
            self.close()
            return False
        self._size += len(data)
        return True

    def _rotated(self, n: int) -> Path:
        return self.path.with_name(f"{self.path.stem}.{n}{self.path.suffix}")

    def _rotate(self) -> None:
        """Close the full file, shift the older ones up by one, start an empty one."""
        self.close()
        try:
            if self.max_files == 1:
                self.path.unlink(missing_ok=True)
            else:
                self._rotated(self.max_files - 1).unlink(missing_ok=True)
                for n in range(self.max_files - 2, 0, -1):
                    if self._rotated(n).exists():
                        self._rotated(n).rename(self._rotated(n + 1))
                self.path.rename(self._rotated(1))
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND,
                               0o644)
        except OSError as exc:
            self.write_errors += 1
            log.error("flight log stopped: cannot rotate %s: %s", self.path, exc)
            return
        self._size = 0
        self.rotations += 1
        self._after_rotate()

    def _after_rotate(self) -> None:
        """What a new file starts with (the CSV header)."""

    def flush(self) -> None:
        """Nothing to do: every line is written when it is made."""

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class FlightLog(_LogFile):
    """Append-only JSON-lines writer with per-kind throttling.

    ``throttle_s`` maps a kind to the minimum interval between two records of that kind;
    records arriving sooner are dropped (and counted in ``dropped``).
    """

    def __init__(
        self, path: str | Path, start_s: float, throttle_s: dict[str, float] | None = None,
        max_bytes: int = 0, max_files: int = 1,
    ) -> None:
        self._open(Path(path), max_bytes, max_files)
        self._start_s = start_s
        self._throttle_s = dict(throttle_s or {})
        self._last_s: dict[str, float] = {}
        self.dropped: dict[str, int] = {}

    def write(self, kind: str, now_s: float, **fields: Any) -> bool:
        """Write one record unless throttled; True when written."""
        if self._fd is None:
            return False
        interval = self._throttle_s.get(kind)
        if interval is not None:
            last = self._last_s.get(kind)
            if last is not None and now_s - last < interval:
                self.dropped[kind] = self.dropped.get(kind, 0) + 1
                return False
            self._last_s[kind] = now_s
        record = {"t": round(now_s - self._start_s, 4), "kind": kind, **_jsonable(fields)}
        return self._write_line(json.dumps(record, separators=(",", ":")) + "\n")

CSV_COLUMNS = (
    "t", "state", "north_m", "east_m", "down_m", "vn_m_s", "ve_m_s", "vd_m_s", "yaw_rad",
    "sp_vn_m_s", "sp_ve_m_s", "sp_vd_m_s", "planner_ms", "min_clearance_m",
    "goal_north_m", "goal_east_m", "goal_down_m",
)


class CsvFlightLog(_LogFile):
    """Flat CSV flight log with FlightLog's ``write`` interface.

    A row is written for each ``odometry`` record, at most one per ``row_interval_s``, with
    the pose and velocity, the supervisor state, the last setpoint sent and the last planner
    step time since the previous row (empty when there was none: e.g. after a pilot
    takeover), the nearest raw scan hit since the previous row, and the goal.
    """

    def __init__(self, path: str | Path, start_s: float, row_interval_s: float = 0.0,
                 max_bytes: int = 0, max_files: int = 1) -> None:
        self._open(Path(path), max_bytes, max_files)
        self._after_rotate()
        self._start_s = start_s
        self._row_interval_s = row_interval_s
        self._last_row_s: float | None = None
        self._state = ""
        self._goal: list[float] = []
        self._setpoint: list[float] = []
        self._planner_ms: float | None = None
        self._clearance_m = math.inf
        self.dropped: dict[str, int] = {}

    def write(self, kind: str, now_s: float, **fields: Any) -> bool:
        """Fold one record into the next row; True when a row was written."""
        if self._fd is None:
            return False
        if kind == "state":
            self._state = str(fields.get("to_state", ""))
        elif kind in ("goal", "waypoint") and fields.get("goal_ned_m") is not None:
            self._goal = [float(v) for v in fields["goal_ned_m"]]
        elif kind == "setpoint":
            self._setpoint = [float(v) for v in fields["vel_ned_m_s"]]
            self._state = str(fields.get("state", self._state))
        elif kind == "plan":
            self._planner_ms = 1e3 * float(fields["step_s"])
        elif kind == "scan" and fields.get("min_clearance_m") is not None:
            self._clearance_m = min(self._clearance_m, float(fields["min_clearance_m"]))
        elif kind == "odometry":
            return self._row(now_s, fields)
        return False

    def _row(self, now_s: float, odom: dict[str, Any]) -> bool:
        if self._last_row_s is not None and now_s - self._last_row_s < self._row_interval_s:
            self.dropped["odometry"] = self.dropped.get("odometry", 0) + 1
            return False
        self._last_row_s = now_s
        pos = [float(v) for v in odom["pos_ned_m"]]
        vel = [float(v) for v in odom.get("vel_ned_m_s", (math.nan,) * 3)]
        sp = self._setpoint or [math.nan] * 3
        goal = self._goal or [math.nan] * 3
        values = [round(now_s - self._start_s, 4), self._state, *pos, *vel,
                  float(odom.get("yaw_rad", math.nan)), *sp,
                  math.nan if self._planner_ms is None else self._planner_ms,
                  self._clearance_m, *goal]
        written = self._write_line(_csv_line(
            ["" if isinstance(v, float) and not math.isfinite(v)
             else (f"{v:.6g}" if isinstance(v, float) else v) for v in values]))
        self._setpoint = []
        self._planner_ms = None
        self._clearance_m = math.inf
        return written

    def _after_rotate(self) -> None:
        self._write_line(_csv_line(CSV_COLUMNS))


def _csv_line(cells: Sequence[Any]) -> str:
    """One CSV row as text, newline included."""
    buf = io.StringIO()
    csv.writer(buf).writerow(cells)
    return buf.getvalue()


def read_flight_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a CSV flight log: floats (nan for an empty cell) except ``state``.

    Raises ValueError naming the file and line for a missing column or a non-number.
    """
    with Path(path).open(encoding="utf-8", newline="") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in CSV_COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"{path}: not a flight CSV (missing columns {', '.join(missing)})")
        raw = list(reader)
    rows = []
    for i, row in enumerate(raw):
        try:
            if None in row or any(row[k] is None for k in CSV_COLUMNS):
                raise ValueError("wrong number of cells")
            rows.append({k: (v if k == "state" else float(v) if v else math.nan)
                         for k in CSV_COLUMNS for v in [row[k]]})
        except ValueError as exc:
            if i == len(raw) - 1:  # a truncated last line (crash mid-write)
                break
            raise ValueError(f"{path}: row {i + 1}: {exc}") from None
    return rows


def read_flight_log(path: str | Path) -> Iterator[dict[str, Any]]:
    """Records of a flight log in order; a truncated last line (crash mid-write) is skipped.

    Raises ValueError naming the file and line for a corrupt line elsewhere.
    """
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            if number == len(lines):
                return
            raise ValueError(f"{path}:{number}: not a JSON record ({exc.msg})") from None
        if not isinstance(record, dict) or "kind" not in record or "t" not in record:
            raise ValueError(f"{path}:{number}: record without 'kind' and 't'")
        yield record
