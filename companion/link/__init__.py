"""MAVLink transport: connection, our heartbeat, the trusted-sender filter, typed events."""
