"""An estimator that hangs (scp-sim --odom-freeze: the same LOCAL_POSITION_NED / ODOMETRY,
timestamps and all) while the LiDAR on the same component streams on: the link's odometry
must keep getting older for the whole freeze. With one boot clock per sender, the frozen
stamp fell 1 s behind the scans', was taken for an autopilot reboot, and the frozen odometry
came out fresh 1.2 s into the freeze (the daemon flew on it)."""

import time

from companion.link import events as ev
from companion.link.mavlink_link import MavlinkLink
from companion.link.params import LinkParams
from tests.integration.support import SimProcess, free_udp_port

FREEZE_AT_S, FREEZE_S = 2.0, 3.0


def test_frozen_odometry_stays_stale_for_the_whole_freeze(tmp_path):
    port = free_udp_port()
    link = MavlinkLink(LinkParams(url=f"udpin:127.0.0.1:{port}"))
    link.open()
    args = ["--world", "forest_a", "--autopilot", "px4", "--connect", f"udpout:127.0.0.1:{port}",
            "--boot-time", "0.5", "--odom-freeze", f"{FREEZE_AT_S}:{FREEZE_S}"]
    ages = []  # (arrival, age)
    try:
        with SimProcess(args, tmp_path / "sim.log"):
            end = time.monotonic() + 9.0
            while time.monotonic() < end:
                for e in link.poll(0.05):
                    if isinstance(e, ev.Odometry):
                        now = time.monotonic()
                        ages.append((now, now - e.time_s))
    finally:
        link.close()
    assert ages
    # the freeze: the first stale message once the link has settled (1 s after the first)
    start = next(i for i, (t, a) in enumerate(ages) if t > ages[0][0] + 1.0 and a > 0.3)
    frozen = [(t, a) for t, a in ages[start:] if t < ages[start][0] + FREEZE_S - 0.7]
    assert frozen[-1][0] - frozen[0][0] > 1.5
    smallest = min(a for _, a in frozen)
    print(f"freeze: {len(frozen)} messages over {frozen[-1][0] - frozen[0][0]:.1f} s, "
          f"ages {frozen[0][1]:.2f} -> {frozen[-1][1]:.2f} s, smallest {smallest:.2f}")
    assert smallest > 0.25, "frozen odometry came out fresh"
    assert ages[-1][1] < 0.2  # and fresh again after it
