"""Flight log: one JSON object per line, written as the flight goes.

Every record has ``t`` (seconds since the log was opened, monotonic) and ``kind``:
``start`` (resolved config), ``state`` (supervisor transitions), ``setpoint``, ``odometry``,
``scan`` (hit points in local NED, throttled), ``plan`` (planner stats), ``rejected``
(malformed input counters), ``summary`` (the end-of-flight summary). Arrays become lists.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np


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


class FlightLog:
    """Append-only JSON-lines writer with per-kind throttling.

    ``throttle_s`` maps a kind to the minimum interval between two records of that kind;
    records arriving sooner are dropped (and counted in ``dropped``).
    """

    def __init__(
        self, path: str | Path, start_s: float, throttle_s: dict[str, float] | None = None
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: IO[str] | None = self.path.open("w", encoding="utf-8")
        self._start_s = start_s
        self._throttle_s = dict(throttle_s or {})
        self._last_s: dict[str, float] = {}
        self.dropped: dict[str, int] = {}

    def write(self, kind: str, now_s: float, **fields: Any) -> bool:
        """Write one record unless throttled; True when written."""
        if self._fh is None:
            return False
        interval = self._throttle_s.get(kind)
        if interval is not None:
            last = self._last_s.get(kind)
            if last is not None and now_s - last < interval:
                self.dropped[kind] = self.dropped.get(kind, 0) + 1
                return False
            self._last_s[kind] = now_s
        record = {"t": round(now_s - self._start_s, 4), "kind": kind, **_jsonable(fields)}
        self._fh.write(json.dumps(record, separators=(",", ":")) + "\n")
        return True

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> FlightLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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
