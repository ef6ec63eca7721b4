"""The physics core: world and forests, LiDAR, vehicle, the in-process simulation, its
ground-truth record and fault injection. No MAVLink here; the faces in ``sim_bridge.mavlink``
put it on the wire."""
