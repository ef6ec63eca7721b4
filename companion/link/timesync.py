"""Autopilot boot time -> our time.monotonic().

The offset ``monotonic_now - time_boot_s`` is estimated as its smallest value over the last
``WINDOW_S`` seconds of messages (the one with the least transport delay). A window, not
all time: the autopilot's clock does not run at exactly our rate (PX4 SITL's ran 1.6 % slow
on a loaded 2-core machine), and an all-time minimum would make its messages look older and
older (0.5 s after 30 s: odometry "stale"). A jump backwards in boot time means the autopilot
rebooted, and the estimate starts again.
"""

from __future__ import annotations

import math
from collections import deque

REBOOT_JUMP_S = 1.0        # boot time going back by more than this = autopilot rebooted
WINDOW_S = 2.0             # the minimum delay is looked for over this much arrival time
# time_usec values larger than this are UNIX time (after 2001), not time since boot.
UNIX_TIME_MIN_US = 1.0e15


class BootClock:
    """Converts autopilot time since boot into local monotonic seconds."""

    def __init__(self) -> None:
        self._window: deque[tuple[float, float]] = deque()  # (arrival_s, offset_s), rising
        self._last_boot_s = -math.inf

    def reset(self) -> None:
        self._window.clear()
        self._last_boot_s = -math.inf

    def to_monotonic(self, time_boot_s: float, arrival_s: float) -> float:
        """Local monotonic time of an autopilot timestamp that arrived at arrival_s.

        Never later than arrival_s; non-finite or negative boot times give arrival_s.
        """
        if not math.isfinite(time_boot_s) or time_boot_s < 0.0:
            return arrival_s
        if time_boot_s < self._last_boot_s - REBOOT_JUMP_S:
            self._window.clear()
        self._last_boot_s = time_boot_s
        offset_s = arrival_s - time_boot_s
        window = self._window
        while window and window[-1][1] >= offset_s:  # monotonic queue: its head is the min
            window.pop()
        window.append((arrival_s, offset_s))
        while window[0][0] < arrival_s - WINDOW_S:
            window.popleft()
        return min(arrival_s, time_boot_s + window[0][1])

    def from_ms(self, time_boot_ms: float, arrival_s: float) -> float:
        return self.to_monotonic(time_boot_ms * 1e-3, arrival_s)

    def from_us(self, time_usec: float, arrival_s: float) -> float:
        """time_usec is either since boot or UNIX time (then only arrival time is known)."""
        if time_usec <= 0 or time_usec >= UNIX_TIME_MIN_US:
            return arrival_s
        return self.to_monotonic(time_usec * 1e-6, arrival_s)
