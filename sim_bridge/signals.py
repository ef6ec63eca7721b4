"""Clean stops on SIGINT / SIGTERM for scp-sim's run loops (simulator and proxy)."""

from __future__ import annotations

import logging
import signal
from collections.abc import Callable

log = logging.getLogger(__name__)


def install_stop(stop: Callable[[], None]) -> None:
    """SIGINT and SIGTERM end the run loop cleanly (so the record is written), even when the
    parent started us with SIGINT ignored (a background job of a non-interactive shell)."""
    def handler(signum: int, frame: object) -> None:
        log.warning("signal %d: stopping", signum)
        stop()
    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
