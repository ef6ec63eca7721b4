"""Put on PYTHONPATH by tests/integration/test_e2e_faults.py: in an ``scp-companion`` process,
``time.time()`` / ``time.time_ns()`` jump by the offsets in ``SCP_WALLCLOCK_JUMPS``
("AT_S:OFFSET_S,..." with AT_S in seconds of the process's monotonic life), as an NTP step or
an RTC set by hand would. Every other process is left alone. Each jump is announced once on
stderr when first seen, so the test knows it happened during the flight."""

import os
import sys
import time

if sys.argv and sys.argv[0].endswith("scp-companion") and os.environ.get("SCP_WALLCLOCK_JUMPS"):
    _real_time = time.time
    _t0 = time.monotonic()
    _jumps = [tuple(float(v) for v in item.split(":"))
              for item in os.environ["SCP_WALLCLOCK_JUMPS"].split(",")]
    _seen: set[int] = set()

    def _jumping_time() -> float:
        alive_s = time.monotonic() - _t0
        offset_s = 0.0
        for i, (at_s, jump_s) in enumerate(_jumps):
            if alive_s >= at_s:
                offset_s += jump_s
                if i not in _seen:
                    _seen.add(i)
                    print(f"WALLCLOCK_JUMP {jump_s:+.0f} s at {alive_s:.1f} s", file=sys.stderr,
                          flush=True)
        return _real_time() + offset_s

    time.time = _jumping_time
    time.time_ns = lambda: int(_jumping_time() * 1e9)
