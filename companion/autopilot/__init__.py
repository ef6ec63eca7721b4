"""Autopilot dialect adapters (PX4 OFFBOARD, ArduPilot GUIDED) behind one small interface."""
