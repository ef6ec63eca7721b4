"""Real autopilot firmware (ArduCopter and PX4 SITL) on loopback, and what we measure on it:
launching it (``firmware``), velocity step responses (``steps``) and the vehicle model
fitted to them (``fit``)."""
