"""The safety state machine: decides what setpoint, if any, goes out."""

from companion.supervisor.limits import (
    LimitParams,
    approach_speed_m_s,
    backaway_velocity,
    clamp_velocity,
    coast_speed_m_s,
    limit_approach,
    limit_sweep,
    predicted_clearance_m,
    stop_distance_m,
    stop_speed_m_s,
)
from companion.supervisor.machine import (
    ENGAGED,
    TERMINAL,
    Decision,
    Mode,
    Observation,
    Request,
    Setpoint,
    State,
    Supervisor,
    SupervisorParams,
    Transition,
)
from companion.supervisor.watchdog import SystemdNotifier

__all__ = [
    "ENGAGED",
    "TERMINAL",
    "Decision",
    "LimitParams",
    "Mode",
    "Observation",
    "Request",
    "Setpoint",
    "State",
    "Supervisor",
    "SupervisorParams",
    "SystemdNotifier",
    "Transition",
    "approach_speed_m_s",
    "backaway_velocity",
    "clamp_velocity",
    "coast_speed_m_s",
    "limit_approach",
    "limit_sweep",
    "predicted_clearance_m",
    "stop_distance_m",
    "stop_speed_m_s",
]
