"""Fuzzing: generated and mutated input through the link's decoding, the scan decoders and
the mission loader. Nothing may escape as an exception, hang, or pass uncounted.

The MAVLink frames start from the seed corpus of real SITL datagrams (tests/fuzz/corpus,
``tests.fuzz.record_corpus``) and are mutated by hypothesis: bit flips, byte overwrites,
truncation, extension, splices, random bytes, and re-encoded messages with valid CRCs whose
fields were replaced by extreme values (NaN, inf, huge, negative), so that the handlers behind
the CRC see them. ``SCP_FUZZ_SCALE`` multiplies the number of examples: 1 in ``make test``
(a few thousand frames), 40 in ``make fuzz`` (over 100,000 frames); each test prints how many
inputs it fed.
"""

from __future__ import annotations

import collections
import math
import os
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.cli.processes import free_udp_port
from companion.config.mission import load_mission, mission_from_dict
from companion.errors import ConfigError
from companion.link import LinkParams
from companion.link.mavlink_link import MavlinkLink
from companion.perception.decode import scan_from_distance_sensor, scan_from_obstacle_distance
from companion.perception.scan import ObstacleScan, ScanRejected
from tests.fuzz.record_corpus import CORPUS_DIR, load

EVENT_MODULES = ("companion.link.events", "companion.perception.scan")  # what poll() returns
pytestmark = pytest.mark.filterwarnings("ignore:Generating overly large repr")
SCALE = max(1, int(os.environ.get("SCP_FUZZ_SCALE", "1")))
REPO = Path(__file__).resolve().parents[2]
EXTREMES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, -1.0, 2**31, -(2**31), 2**64,
            65535, 65536, 1e-300)


def fuzz_settings(examples: int):
    return settings(max_examples=examples * SCALE, deadline=None, derandomize=True,
                    database=None, suppress_health_check=list(HealthCheck))


def _corpus() -> dict[str, list[bytes]]:
    out = {}
    for kind in ("arducopter", "px4"):
        path = CORPUS_DIR / f"{kind}.bin"
        if path.is_file():
            out[kind] = load(path)
    return out


CORPUS = _corpus()
SEEDS = [d for group in CORPUS.values() for d in group]
FED = collections.Counter()  # inputs fed per test, reported at the end of each


def _parse(data: bytes) -> list:
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    return [m for m in (mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]


def _reencode(data: bytes, field_index: int, value: object) -> bytes:
    """The corpus message with one field replaced, packed again with a valid CRC (or the
    original bytes when the value does not fit the field's wire type)."""
    msgs = _parse(data)
    if not msgs:
        return data
    msg = msgs[0]
    names = msg.get_fieldnames()
    if not names:
        return data
    name = names[field_index % len(names)]
    old = getattr(msg, name)
    if isinstance(old, list):
        value = [value] * len(old)
    setattr(msg, name, value)
    mav = mavlink.MAVLink(None, srcSystem=msg.get_srcSystem(), srcComponent=msg.get_srcComponent())
    try:
        return bytes(msg.pack(mav))
    except Exception:  # the value does not fit this field: keep the frame as it was
        return data


def _mutate(data: bytes, ops: list[tuple[int, int, int]]) -> bytes:
    """Byte-level mutations: (kind, position, value) applied in order."""
    buf = bytearray(data)
    for kind, pos, value in ops:
        if not buf:
            buf = bytearray([value])
            continue
        i = pos % len(buf)
        if kind == 0:
            buf[i] ^= 1 << (value % 8)  # bit flip
        elif kind == 1:
            buf[i] = value  # overwrite
        elif kind == 2:
            del buf[i:]  # truncate
        elif kind == 3:
            buf[i:i] = bytes([value]) * (1 + value % 7)  # insert
        else:
            buf += SEEDS[value % len(SEEDS)][: 1 + pos % 40]  # splice another frame's start
    return bytes(buf) or b"\xfd"


seed_frames = st.sampled_from(SEEDS) if SEEDS else st.just(b"\xfd\x00")
mutated = st.builds(_mutate, seed_frames,
                    st.lists(st.tuples(st.integers(0, 4), st.integers(0, 300), st.integers(0, 255)),
                             min_size=1, max_size=4))
reencoded = st.builds(_reencode, seed_frames, st.integers(0, 40),
                      st.sampled_from(EXTREMES) | st.floats() | st.integers(-2**40, 2**40))
noise = st.binary(min_size=1, max_size=300)


def _scan_frame(compid: int, distances: list[int], increment: int, increment_f: float,
                offset: float, dmin: int, dmax: int, frame: int) -> bytes:
    """An OBSTACLE_DISTANCE from the autopilot's system (no SITL sends one: LiDARs do), with
    whatever fits the wire types."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=compid)
    dist = (distances + [65535] * 72)[:72]
    return bytes(mavlink.MAVLink_obstacle_distance_message(
        0, 0, dist, increment, dmin, dmax, increment_f, offset, frame).pack(mav))


u16 = st.integers(0, 65535)
scan_frames = st.builds(_scan_frame, st.sampled_from((1, 158, 196, 200)),
                        st.lists(u16, max_size=72), st.integers(0, 255),
                        st.floats(width=32) | st.sampled_from((0.0, math.nan, math.inf)),
                        st.floats(width=32), u16, u16, st.integers(0, 255))
frames = st.one_of(mutated, reencoded, noise, seed_frames, scan_frames)


AUTOPILOT_ADDR = ("127.0.0.1", 14580)
STRANGER_ADDR = ("127.0.0.1", 40000)


class QueuePort:
    """The link's udpin socket with its reads replaced by a queue of (datagram, sender)."""

    def __init__(self, real) -> None:
        self._real = real
        self.queue: collections.deque[tuple[bytes, tuple[str, int]]] = collections.deque()

    def recvfrom(self, n: int) -> tuple[bytes, tuple[str, int]]:
        if not self.queue:
            raise BlockingIOError
        return self.queue.popleft()

    def __getattr__(self, name: str):
        return getattr(self._real, name)


class FeedLink:
    """A MavlinkLink on a real udpin connection whose socket reads come from a queue."""

    def __init__(self) -> None:
        self.link = MavlinkLink(LinkParams(url=f"udpin:127.0.0.1:{free_udp_port()}"))
        self.link.open()
        self.port = QueuePort(self.link._conn.port)
        self.link._conn.port = self.port

    def feed(self, data: bytes, sender: tuple[str, int] = AUTOPILOT_ADDR) -> list:
        """Poll with one datagram waiting: its events (the link must not raise)."""
        self.port.queue.append((data, sender))
        events = self.link.poll(0.0)
        assert not self.port.queue, "the link left a datagram unread"
        return events

    def counted(self) -> int:
        return sum(self.link.counters.values())

    def close(self) -> None:
        self.port.queue.clear()
        self.link._conn.port = self.port._real
        self.link.close()


@pytest.fixture
def feed_link():
    fl = FeedLink()
    for kind in ("px4", "arducopter"):  # identify the autopilot: the handlers behind the filter run
        for data in CORPUS.get(kind, []):
            fl.feed(data)
        if fl.link.autopilot_kind:
            break
    yield fl
    FED.update({f"link counter {k}": v for k, v in fl.link.counters.items()})
    fl.close()


@pytest.mark.skipif(not SEEDS, reason="no seed corpus in tests/fuzz/corpus "
                    "(record it with python -m tests.fuzz.record_corpus)")
@fuzz_settings(120)
@given(batch=st.lists(st.tuples(frames, st.integers(0, 9)), min_size=10, max_size=40))
def test_link_survives_and_counts_every_frame(feed_link, batch):
    for data, who in batch:
        before = feed_link.counted()
        leftover = feed_link.link._conn.mav.buf_len()
        t0 = time.monotonic()
        events = feed_link.feed(data, STRANGER_ADDR if who == 0 else AUTOPILOT_ADDR)
        assert time.monotonic() - t0 < 1.0, "one datagram took over a second"
        # a datagram is counted (a message, bad data, a rejection) when it is read, or, when
        # its bytes stay in the parser, when the next one drops them
        assert feed_link.counted() > before or feed_link.link._conn.mav.buf_len() > 0 or leftover
        assert all(type(e).__module__ in EVENT_MODULES for e in events)
        FED["link frames"] += 1
    assert feed_link.link.autopilot_kind is not None


finite_or_not = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(EXTREMES)
anything = (st.none() | st.booleans() | st.integers(-2**70, 2**70) | finite_or_not
            | st.text(max_size=5) | st.lists(st.integers(-10, 70000), max_size=5))
distances = (st.lists(st.integers(-5, 70000), min_size=0, max_size=80)
             | st.lists(finite_or_not, max_size=80) | anything)


@fuzz_settings(400)
@given(time_s=finite_or_not, dist=distances, inc=anything | st.integers(-5, 400),
       inc_f=anything | finite_or_not, offset=anything | finite_or_not,
       dmin=anything | st.integers(-5, 70000), dmax=anything | st.integers(-5, 70000),
       frame=anything | st.integers(0, 30))
def test_obstacle_distance_decoder_accepts_or_rejects(time_s, dist, inc, inc_f, offset, dmin,
                                                     dmax, frame):
    FED["OBSTACLE_DISTANCE"] += 1
    try:
        scan = scan_from_obstacle_distance(time_s, dist, inc, inc_f, offset, dmin, dmax, frame)
    except ScanRejected as exc:
        assert exc.reason
        return
    assert isinstance(scan, ObstacleScan)
    assert np.all(np.isfinite(scan.bearings_rad)) and not np.any(scan.ranges_m < 0)


@fuzz_settings(400)
@given(time_s=finite_or_not, current=anything | st.integers(-5, 70000),
       dmin=anything | st.integers(-5, 70000), dmax=anything | st.integers(-5, 70000),
       orientation=anything | st.integers(0, 300), quality=anything | st.integers(0, 300))
def test_distance_sensor_decoder_accepts_or_rejects(time_s, current, dmin, dmax, orientation,
                                                   quality):
    FED["DISTANCE_SENSOR"] += 1
    try:
        scan = scan_from_distance_sensor(time_s, current, dmin, dmax, orientation, quality)
    except ScanRejected as exc:
        assert exc.reason
        return
    assert scan is None or isinstance(scan, ObstacleScan)


EXAMPLE = yaml.safe_load((REPO / "configs" / "mission_example.yaml").read_text())


def _paths(tree: object, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a nested dict/list document."""
    out = [prefix]
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += _paths(v, (*prefix, i))
    return out


PATHS = _paths(EXAMPLE)
yaml_values = st.recursive(anything, lambda inner: st.lists(inner, max_size=3)
                           | st.dictionaries(st.text(max_size=8), inner, max_size=3), max_leaves=6)


def _replace(doc: object, path: tuple, value: object) -> object:
    """doc with the node at path replaced by value (a deep copy along the path)."""
    if not path:
        return value
    if isinstance(doc, dict):
        return {**doc, path[0]: _replace(doc.get(path[0]), path[1:], value)}
    if isinstance(doc, list) and isinstance(path[0], int) and path[0] < len(doc):
        return [*doc[:path[0]], _replace(doc[path[0]], path[1:], value), *doc[path[0] + 1:]]
    return doc


@fuzz_settings(300)
@given(edits=st.lists(st.tuples(st.sampled_from(PATHS), yaml_values), min_size=1, max_size=3))
def test_mission_loader_accepts_or_names_the_error(edits):
    doc = EXAMPLE
    for path, value in edits:
        doc = _replace(doc, path, value)
    FED["mission documents"] += 1
    try:
        mission_from_dict(doc, "fuzz.yaml")
    except ConfigError as exc:
        assert str(exc).startswith("fuzz.yaml")


@fuzz_settings(200)
@given(text=st.text(max_size=400) | st.builds(lambda s, cut: s[:cut],
                                               st.just((REPO / "configs" / "mission_example.yaml")
                                                       .read_text()), st.integers(0, 4000)))
def test_mission_file_loader_accepts_or_names_the_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "mission.yaml"
    path.write_text(text)
    FED["mission files"] += 1
    try:
        load_mission(path)
    except ConfigError as exc:
        assert str(exc).startswith(str(path))


def teardown_module() -> None:
    print("\nfuzz inputs fed:", dict(FED))
