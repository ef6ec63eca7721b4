# The mission the demo and the end-to-end tests fly against scp-sim on loopback.
#   scp-sim --world forest_a --autopilot px4 --connect udpout:127.0.0.1:14540
#   scp-companion run --config configs/sim.yaml [--goal 18,0,1.5]
# It arms, takes off and switches to OFFBOARD / GUIDED by itself. Every key not written
# here keeps its default (`scp-companion check-config configs/sim.yaml` prints them all).
connection:
  url: udpin:127.0.0.1:14540      # scp-sim sends to us with --connect udpout:127.0.0.1:14540
  link_timeout_s: 2.0
goal:                             # forest_a / forest_b goal; --goal NORTH,EAST,ALT replaces it
  north_m: 18.0
  east_m: 0.0
  alt_m: 1.5
  relative: false
supervisor:
  auto_arm_takeoff: true          # the simulator has no pilot: we arm, take off and engage
  takeoff_alt_m: 1.5
  armable_timeout_s: 60.0
  arrive_radius_m: 0.5
  on_arrival: hold
  reengage_after_link_loss: false
  limits:
    speed_max_m_s: 2.0
    alt_min_m: 0.5
    alt_max_m: 5.0
    geofence_radius_m: 60.0
planner:
  kind: scp_svgd
rates:
  planner_hz: 10.0
  setpoint_hz: 20.0
  status_hz: 1.0
logging:
  dir: logs
  format: jsonl
  level: INFO
