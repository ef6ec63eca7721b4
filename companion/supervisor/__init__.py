"""The safety state machine: decides what setpoint, if any, goes out."""
