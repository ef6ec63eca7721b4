# A three-waypoint mission through forest_a against scp-sim's PX4 personality, one waypoint
# in lat/lon (about PX4 SITL's default home, Zurich 47.397742, 8.545594, which scp-sim also
# uses unless --home says otherwise):
#   scp-sim --world forest_a --autopilot px4 --connect udpout:127.0.0.1:14540 \
#       --gcs udpout:127.0.0.1:14550
#   scp-companion run --config configs/sim_waypoints.yaml
# Everything else is configs/sim.yaml's. With --autopilot ardupilot (home CMAC) the lat/lon
# waypoint lies on the other side of the Earth: the daemon refuses it (beyond the geofence,
# exit 2, "scp: wp 2 is ... m from home (geofence 60 m)").
connection:
  url: udpin:127.0.0.1:14540
  link_timeout_s: 2.0
mission:
  acceptance_radius_m: 0.8        # intermediate waypoints; within it the next one is flown
  waypoints:
    - {north_m: 4.5, east_m: 2.2, alt_m: 1.5}                   # from where the mission starts
    - {lat_deg: 47.3978409, lon_deg: 8.5455741, alt_m: 2.0}      # 11 m north, 1.5 m west of home
    - [18.0, 0.0, -1.5]                                          # local NED: forest_a's goal
supervisor:
  auto_arm_takeoff: true
  takeoff_alt_m: 1.5
  armable_timeout_s: 60.0
  arrive_radius_m: 0.5
  on_arrival: hold                # hold | land | return
  limits:
    speed_max_m_s: 2.0
    alt_min_m: 0.5
    alt_max_m: 5.0
    geofence_radius_m: 60.0
planner:
  kind: scp_svgd
rates:
  gcs_hz: 1.0                     # NAMED_VALUE_FLOAT scp_hz, scp_clr_m, scp_wp_m, scp_wp
logging:
  dir: logs
