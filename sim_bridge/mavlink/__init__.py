"""The MAVLink faces of the simulator: autopilot personalities (PX4, ArduPilot Copter), the
bridge that puts a Simulation behind them on sockets, OBSTACLE_DISTANCE encoding, and the
proxy that adds a virtual forest to a real autopilot's link."""
