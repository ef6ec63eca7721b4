"""Fine-mode OBSTACLE_DISTANCE: several messages of one revolution merge into one scan."""

import math

import numpy as np
import pytest

from companion.perception import ScanAssembler, ScanRejected, scan_from_obstacle_distance


def _part(time_s: float, offset_deg: float, value_cm: int, increment_f: float = 1.0, **kw):
    fields = dict(
        time_s=time_s,
        distances_cm=[value_cm] * 72,
        increment_deg=0,
        increment_f=increment_f,
        angle_offset_deg=offset_deg,
        min_distance_cm=20,
        max_distance_cm=1200,
        frame=12,
    )
    fields.update(kw)
    return fields


def _add(asm: ScanAssembler, *args, **kw):
    """Decode one message built by _part and add it, as the daemon does."""
    return asm.add_scan(scan_from_obstacle_distance(**_part(*args, **kw)))


def test_five_fine_messages_make_one_revolution():
    asm = ScanAssembler()
    offsets = [0.0, 72.0, 144.0, 216.0, 288.0]
    out = []
    for k, off in enumerate(offsets):
        out.append(_add(asm, 2.0 + 0.001 * k, off, 100 + k))
    assert [len(o) for o in out] == [0, 0, 0, 0, 1]
    scan = out[-1][0]
    assert scan.ranges_m.shape == (360,)
    assert scan.time_s == pytest.approx(2.0)  # the earliest part's time
    deg = np.rad2deg(scan.bearings_rad) % 360.0
    np.testing.assert_allclose(np.sort(deg), np.arange(360.0), atol=1e-9)
    # each bearing keeps its own message's range: 150 deg came from the third message
    assert scan.ranges_m[np.argmin(np.abs(deg - 150.0))] == pytest.approx(1.02)
    assert np.all(np.diff(scan.bearings_rad) > 0)  # sorted by bearing


def test_order_of_parts_does_not_matter():
    asm = ScanAssembler()
    for off in [144.0, 0.0, 288.0, 72.0]:
        assert _add(asm, 1.0, off, 300) == []
    (scan,) = _add(asm, 1.0, 216.0, 300)
    assert scan.ranges_m.shape == (360,)


def test_coarse_message_comes_out_at_once():
    asm = ScanAssembler()
    (scan,) = _add(asm, 1.0, 0.0, 300, increment_f=0.0, increment_deg=5)
    assert scan.ranges_m.shape == (72,)


def test_new_time_starts_a_new_revolution_and_finishes_the_partial_one():
    asm = ScanAssembler(window_s=0.05)
    assert _add(asm, 1.0, 0.0, 300) == []
    assert _add(asm, 1.0, 72.0, 300) == []
    (partial,) = _add(asm, 1.1, 144.0, 400)  # too late for the first revolution
    assert partial.ranges_m.shape == (144,) and partial.time_s == 1.0
    # a coarse full message cuts the pending part off and comes out itself
    out = _add(asm, 1.2, 0.0, 500, increment_f=0.0, increment_deg=5)
    assert [s.time_s for s in out] == [1.1, 1.2]
    assert asm.flush() == []


def test_repeated_angle_starts_a_new_revolution():
    asm = ScanAssembler(window_s=1.0)
    _add(asm, 1.0, 0.0, 300, increment_f=2.0)  # covers 0..144 deg
    (first,) = _add(asm, 1.01, 20.0, 300, increment_f=2.0)  # mostly overlaps: next rev.
    assert first.ranges_m.shape == (72,)
    (pending,) = asm.flush()
    assert pending.time_s == 1.01


def test_frame_or_range_change_starts_a_new_revolution():
    asm = ScanAssembler()
    _add(asm, 1.0, 0.0, 300)
    assert len(_add(asm, 1.0, 72.0, 300, frame=0)) == 1
    assert len(_add(asm, 1.0, 144.0, 300, frame=0, max_distance_cm=800)) == 1


def test_rejected_message_leaves_pending_revolution_untouched():
    asm = ScanAssembler()
    _add(asm, 1.0, 0.0, 300)
    with pytest.raises(ScanRejected) as info:
        _add(asm, 1.0, 72.0, 300, increment_f=0.0, increment_deg=0)
    assert info.value.reason == "increment_zero"
    (pending,) = asm.flush()
    assert pending.ranges_m.shape == (72,)


def test_window_validation():
    with pytest.raises(ValueError, match="window_s"):
        ScanAssembler(window_s=-1.0)


@pytest.mark.parametrize("increment_f", [0.3, 1.25, 2.5, 3.6, 4.5, 0.7])
def test_fine_revolutions_of_various_widths_complete_exactly_once(increment_f):
    asm = ScanAssembler()
    span = 72 * increment_f
    n_msgs = math.ceil(360 / span - 1e-9)
    offsets = [k * span for k in range(n_msgs)]
    outs = []
    for off in offsets:
        used = min(72, math.ceil((360.0 - off) / increment_f - 1e-9))
        d = [250] * used + [65535] * (72 - used)
        # angles travel as float32 in MAVLink
        inc32, off32 = float(np.float32(increment_f)), float(np.float32(off))
        outs.append(_add(asm, 3.0, off32, 0, increment_f=inc32, distances_cm=d))
    assert [len(o) for o in outs] == [0] * (len(offsets) - 1) + [1]
    scan = outs[-1][0]
    assert scan.ranges_m.shape == (math.ceil(360 / increment_f - 1e-9),)
    assert np.all(scan.ranges_m == 2.5)
