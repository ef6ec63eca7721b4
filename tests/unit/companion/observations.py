"""Hand-made supervisor observations shared by the supervisor tests: a vehicle flying in the
offboard mode at (1, 0, -1.5) m NED with fresh data, commanded 1 m/s north, and the pilot's
way of handing it to us."""

import numpy as np

from companion.supervisor import Decision, Mode, Observation, Supervisor

GOAL = np.array([20.0, 0.0, -1.5])
HOME = np.zeros(3)


def obs(t: float, **kw) -> Observation:
    """An Observation at time t; keyword arguments replace fields."""
    base = dict(
        now_s=t,
        link_alive=True,
        odometry_age_s=0.05,
        scan_age_s=0.05,
        mode=Mode.OFFBOARD,
        armed=True,
        armable=True,
        in_air=True,
        pos_ned_m=np.array([1.0, 0.0, -1.5]),
        home_ned_m=HOME,
        goal_ned_m=GOAL,
        plan_vel_ned_m_s=np.array([1.0, 0.0, 0.0]),
    )
    base.update(kw)
    return Observation(**base)


def engage(sup: Supervisor, t: float = 0.0, **kw) -> Decision:
    """Hand a fresh supervisor the airborne vehicle as a pilot does: it is seen in a pilot mode
    (POSCTL / LOITER) at t, and at t + 0.05 the pilot selects OFFBOARD / GUIDED; returns that
    step's Decision (FLYING). Keyword arguments go to every observation."""
    sup.step(obs(t, **{**kw, "mode": Mode.OTHER}))  # WAIT_LINK -> WAIT_DATA
    sup.step(obs(t + 0.025, **{**kw, "mode": Mode.OTHER}))  # -> WAIT_OFFBOARD
    return sup.step(obs(t + 0.05, **kw))
