"""scp-companion: reactive forest navigation for PX4 / ArduPilot with SCP-MPPI."""

__version__ = "0.1.0"
