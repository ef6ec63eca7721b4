"""Hand-made supervisor observations shared by the supervisor tests: a vehicle flying in the
offboard mode at (1, 0, -1.5) m NED with fresh data, commanded 1 m/s north."""

import numpy as np

from companion.supervisor import Mode, Observation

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
