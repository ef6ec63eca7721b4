"""The exception tree of scp-companion.

    CompanionError
    ├── ConfigError        bad YAML, unknown key, wrong type, out-of-range value
    ├── LinkError          the MAVLink connection cannot be opened or has failed
    ├── AutopilotRejected  the autopilot refused a command (COMMAND_ACK not ACCEPTED)
    └── PlannerError       the planner was given bad parameters or produced unusable output

Catch ``CompanionError`` at the level you care about; in the control loop errors go to the
supervisor, which alone decides to brake, hold or hand back control.
"""


class CompanionError(Exception):
    """Base of every error scp-companion raises on purpose."""


class ConfigError(CompanionError, ValueError):
    """A configuration file or parameter is invalid; the message says what to fix."""


class LinkError(CompanionError):
    """The MAVLink link could not be opened or failed."""


class AutopilotRejected(CompanionError):  # noqa: N818 (the name STYLE.md gives)
    """The autopilot answered a command with a result other than ACCEPTED."""


class PlannerError(CompanionError, ValueError):
    """Bad planner parameters or inputs (raised as a ValueError subclass)."""
