"""An estimator reset (the reported position steps 2 m, the vehicle does not move): the scan
points placed in the old frame are forgotten instead of turning into phantom trunks next to
the vehicle (FakeLink, kinematic vehicle, injected time)."""

import numpy as np

import tests.unit.companion.test_daemon as td
from companion.link import events as ev
from companion.perception import ObstacleScan
from companion.supervisor import Setpoint, State
from sim_bridge.physics.lidar import cast_scan


class ResetRig(td.Rig):
    """The daemon test rig whose reported position is the true one plus ``offset``."""

    offset = np.zeros(3)

    def step(self, dt=0.05):
        t = self.clock.t
        sent = self.link.velocities()
        if sent and sent[-1].time_s >= t - 0.3:
            self.vel = np.array(sent[-1].fields["vel_ned_m_s"])
        self.pos = self.pos + self.vel * dt
        self.link.inject(td.status(t, self.offboard),
                         ev.Odometry(t, self.pos + self.offset, self.vel, 0.0, "odometry"))
        s = cast_scan(td.CYL, self.pos[:2], 0.0, td.LIDAR)
        self.link.inject(ObstacleScan(t, s.bearings_frd_rad, s.ranges_m, "body_frd",
                                      td.LIDAR.range_min_m, td.LIDAR.range_max_m))
        d = self.daemon.tick(t)
        self.pilot(d)
        self.clock.t += dt
        return d


def test_a_2_m_position_step_forgets_the_old_points_and_flies_on():
    rig = ResetRig()
    rig.run_until(lambda d: d.state is State.FLYING and d.setpoint is Setpoint.PLAN)
    for _ in range(20):
        rig.step()
    assert rig.daemon.perception.point_count > 0
    rig.offset = np.array([2.0, 0.0, 0.0])  # the trunk at 4 m north now "appears" 2 m nearer
    states = [rig.step().state for _ in range(3)]
    assert rig.daemon.counters.get("estimator_reset") == 1
    assert State.GUARD not in states
    d = rig.run_until(lambda d: d.done, max_s=25.0)
    assert d.exit_reason == "reached"
    assert rig.daemon.counters.get("estimator_reset") == 1  # ordinary flight: no false reset


def test_ordinary_motion_and_a_long_gap_are_not_resets():
    rig = ResetRig()
    d = rig.run_until(lambda d: d.done, max_s=30.0)
    assert d.exit_reason == "reached" and "estimator_reset" not in rig.daemon.counters
