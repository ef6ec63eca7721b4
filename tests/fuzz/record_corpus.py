"""Record the seed corpus of the fuzz tests: real MAVLink datagrams from the SITL firmware.

    .venv/bin/python -m tests.fuzz.record_corpus [--seconds 25]

Starts ArduCopter and PX4 SITL from ../shared/sitl (PX4 needs root for its namespace), asks
each for what the daemon asks (HOME_POSITION, ODOMETRY, a COMMAND_ACK), listens as the
companion would, and keeps up to PER_TYPE datagrams of every message type in
tests/fuzz/corpus/<firmware>.bin: each datagram as a 2-byte big-endian length and its bytes.
"""

from __future__ import annotations

import argparse
import collections
import struct
import sys
import tempfile
import time
from pathlib import Path

from sim_bridge.sitl import firmware as fw

CORPUS_DIR = Path(__file__).resolve().parent / "corpus"
PER_TYPE = 4  # datagrams kept per message type


def record(firmware: fw.Firmware, seconds: float) -> list[bytes]:
    """Datagrams the firmware sent to its companion link within ``seconds``."""
    conn = firmware.connect()
    mav = conn.mav
    kept: dict[str, list[bytes]] = collections.defaultdict(list)
    deadline = time.monotonic() + seconds
    next_ask = 0.0
    while time.monotonic() < deadline:
        now = time.monotonic()
        if now >= next_ask:
            next_ask = now + 2.0
            mav.heartbeat_send(18, 8, 0, 0, 4)  # onboard controller, as the daemon
            mav.command_long_send(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)  # REQUEST_MESSAGE home
            mav.command_long_send(1, 1, 511, 0, 331, 50000, 0, 0, 0, 0, 0)  # ODOMETRY 20 Hz
            mav.request_data_stream_send(1, 0, 0, 10, 1)  # ArduPilot: every stream at 10 Hz
        if not conn.select(0.1):
            continue
        data = conn.recv()
        if not data:
            continue
        msgs = mav.parse_buffer(data) or []
        for msg in msgs[:1]:
            if len(kept[msg.get_type()]) < PER_TYPE:
                kept[msg.get_type()].append(bytes(data))
    conn.close()
    return [d for group in kept.values() for d in group]


def save(path: Path, datagrams: list[bytes]) -> None:
    path.write_bytes(b"".join(struct.pack(">H", len(d)) + d for d in datagrams))


def load(path: Path) -> list[bytes]:
    """The datagrams of a corpus file."""
    data, out, i = path.read_bytes(), [], 0
    while i + 2 <= len(data):
        (n,) = struct.unpack_from(">H", data, i)
        out.append(data[i + 2:i + 2 + n])
        i += 2 + n
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=25.0)
    args = parser.parse_args()
    reason = fw.missing_reason()
    if reason:
        print(f"record_corpus: {reason}")
        return 2
    CORPUS_DIR.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("arducopter", "px4"):
            work = Path(tmp) / kind
            firmware = (fw.start_px4(work) if kind == "px4" else
                        fw.start_arducopter(work, port=fw.free_udp_port(), instance=7))
            with firmware:
                datagrams = record(firmware, args.seconds)
            save(CORPUS_DIR / f"{kind}.bin", datagrams)
            print(f"{kind}: {len(datagrams)} datagrams, "
                  f"{sum(map(len, datagrams))} bytes -> {CORPUS_DIR / f'{kind}.bin'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
