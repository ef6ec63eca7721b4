"""What the daemon wires in once the autopilot's kind is known: the configured parameters stay
as they are, the supervisor uses at least what the autopilot needs (FakeLink, injected time)."""

import numpy as np
import pytest

from companion.autopilot import make_autopilot
from companion.config.mission import ControlParams
from companion.daemon import Daemon, DaemonParams
from companion.link import events as ev
from companion.link.fake import FakeLink
from companion.perception import Perception
from companion.planner import PlannerConfig, make_planner
from companion.supervisor import LimitParams, State, Supervisor, SupervisorParams


def wired(kind: str, params: SupervisorParams, factor: float = 1.3) -> Daemon:
    t = {"now": 10.0}
    link = FakeLink(kind, clock=lambda: t["now"])
    planner = make_planner(PlannerConfig(kind="scp").with_changes(
        mppi={"num_samples": 10}, dynamics={"horizon_steps": 20}), np.random.default_rng(0))
    daemon = Daemon(link, lambda k: make_autopilot(link, k, clock=lambda: t["now"]), planner,
                    Perception(), Supervisor(params), np.array([5.0, 0.0, -1.5]),
                    DaemonParams(control=ControlParams(prestream_factor=factor),
                                 planner_thread=False), clock=lambda: t["now"])
    link.inject(ev.LinkStatus(t["now"], True, "heartbeat"))
    daemon.tick(t["now"])
    assert daemon.autopilot is not None
    return daemon


def test_longer_configured_prestream_is_kept():
    d = wired("px4", SupervisorParams(prestream_s=3.0))
    assert d.supervisor.params.prestream_s == 3.0
    assert d.supervisor.prestream_s == 3.0


def test_prestream_raised_to_the_autopilot_need_without_touching_params():
    p = SupervisorParams(prestream_s=0.2)
    d = wired("px4", p, factor=1.3)
    assert d.supervisor.params is p
    assert d.supervisor.prestream_s == pytest.approx(1.5 * 1.3)
    d = wired("ardupilot", SupervisorParams(prestream_s=0.2))
    assert d.supervisor.prestream_s == pytest.approx(0.2)


@pytest.mark.parametrize(("kind", "coast_s"), [("px4", 1.3), ("ardupilot", 3.3)])
def test_link_loss_coast_comes_from_the_adapter(kind, coast_s):
    p = SupervisorParams()
    d = wired(kind, p)
    assert d.supervisor.limits.link_loss_coast_s == pytest.approx(coast_s)
    assert d.supervisor.params.limits.link_loss_coast_s == p.limits.link_loss_coast_s


def test_link_loss_coast_follows_the_autopilots_answer():
    d = wired("px4", SupervisorParams())
    d.link.inject(ev.ParamValue(10.0, "COM_OF_LOSS_T", 0.5, 9))  # MAV_PARAM_TYPE_REAL32
    d.tick(10.05)
    assert d.supervisor.limits.link_loss_coast_s == pytest.approx(0.8)
    # a configured floor stays a floor
    d = wired("ardupilot", SupervisorParams(limits=LimitParams(link_loss_coast_s=2.0)))
    d.link.inject(ev.ParamValue(10.0, "GUID_TIMEOUT", 1.0, 9))
    d.tick(10.05)
    assert d.supervisor.limits.link_loss_coast_s == pytest.approx(2.0)


def test_link_lost_shutdown_sends_zero_velocity_anyway():
    d = wired("ardupilot", SupervisorParams())
    link = d.link
    now = 10.05
    link.inject(ev.VehicleStatus(now, 1, 1, "ardupilotmega", 2, True, 1 | 128, 4, "GUIDED",
                                 True, 4),
                ev.LandedStateChanged(now, "in_air"),
                ev.Odometry(now, (0.0, 0.0, -1.5), (1.0, 0.0, 0.0), 0.0, "odometry"))
    d.supervisor.step(d.observe(now))  # -> WAIT_DATA
    d.supervisor.state = State.FLYING  # engaged (the flight itself is tested elsewhere)
    link.inject(ev.LinkStatus(now, False, "heartbeat timeout"))
    dec = d.tick(now + 0.05)
    assert dec.state is State.LINK_LOST and dec.done
    n = len(link.velocities())
    d.shutdown("link_lost", release_wait_s=0.0)
    zeros = link.velocities()[n:]
    assert len(zeros) >= 5 and all(z.fields["vel_ned_m_s"] == (0.0, 0.0, 0.0) for z in zeros)
