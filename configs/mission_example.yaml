# A real-drone mission: a Raspberry Pi (or similar) wired to the flight controller's TELEM2.
# Check it before every flight:   scp-companion check-config /etc/scp-companion/mission.yaml
#
# Safety: scp-companion only commands velocity while the autopilot is in OFFBOARD (PX4) or
# GUIDED (ArduPilot). Switch out of that mode on your RC at any time and it stops at once and
# does not take control back. Keep the autopilot's own failsafes (RC loss, geofence,
# COM_OF_LOSS_T / GUID_TIMEOUT) configured: they are the last line of defence.

connection:
  # Serial: device,baud. PX4: set MAV_1_CONFIG = TELEM2, MAV_1_MODE = Onboard, SER_TEL2_BAUD
  # 921600. ArduPilot: SERIAL2_PROTOCOL = 2 (MAVLink 2), SERIAL2_BAUD = 921.
  # Over a network use e.g. udpin:0.0.0.0:14540 (PX4 SITL / mavlink-router) or tcp:HOST:5760.
  url: /dev/ttyAMA0,921600
  autopilot_sysid: 1              # only this system is trusted (null = first autopilot seen)
  autopilot_compid: 1             # MAV_COMP_ID_AUTOPILOT1
  our_compid: 196                 # MAV_COMP_ID_OBSTACLE_AVOIDANCE
  heartbeat_hz: 1.0
  link_timeout_s: 3.0             # no autopilot HEARTBEAT for this long = link lost
  odometry_source: auto           # ArduPilot never sends ODOMETRY: LOCAL_POSITION_NED + ATTITUDE
  # MAVLink 2 signing (docs/install-companion.md): install the key in the autopilot first
  # (ArduPilot: SETUP_SIGNING over USB; the companion on a TELEM port), then uncomment:
  # signing:
  #   key_file: /etc/scp-companion/signing.key     # 64 hex digits, owner-only (chmod 600)
  #   require_signed: true                         # drop unsigned frames, not just bad ones
  #   timestamp_file: /var/lib/scp-companion/signing-timestamp   # the unit's StateDirectory

autopilot:
  command_timeout_s: 0.5          # re-send a command after 0.5 s without COMMAND_ACK ...
  command_attempts: 4             # ... four times in all
  ardupilot_hold_mode: LOITER     # leaving GUIDED: zero velocity, BRAKE, then this mode
  ardupilot_brake_s: 1.0
  ardupilot_require_ekf: true     # do not try to arm before the EKF has an absolute position

mission:
  # Waypoints in order. Each is local (north_m / east_m in metres from where the mission
  # starts; add `relative: false` for the autopilot's local NED frame, or write the list
  # form [north_m, east_m, down_m]) or global (lat_deg / lon_deg, WGS-84 degrees, as
  # QGroundControl shows them). alt_m is above home in both cases. Lat/lon waypoints are
  # placed when the autopilot's HOME_POSITION arrives (the daemon waits for it before it
  # engages) and are refused then if they lie beyond supervisor.limits.geofence_radius_m.
  # A single `goal:` section (north_m, east_m, alt_m) is the one-waypoint mission.
  acceptance_radius_m: 1.0        # default of every waypoint (null: supervisor.arrive_radius_m)
  waypoints:
    - {north_m: 15.0, east_m: 0.0, alt_m: 2.5}
    - {lat_deg: 47.3982, lon_deg: 8.5457, alt_m: 2.5, acceptance_radius_m: 1.5}
    - {north_m: 40.0, east_m: 5.0, alt_m: 2.5}

supervisor:
  # false: take off yourself, switch to OFFBOARD/GUIDED on the RC, and we engage only then
  # (while you fly armed we stream zero velocity, which PX4 needs to accept OFFBOARD and both
  # autopilots ignore in any other mode). Even with true, a vehicle already airborne when the
  # daemon starts is never taken: it waits for you to select OFFBOARD/GUIDED.
  auto_arm_takeoff: false
  takeoff_alt_m: 2.5
  armable_timeout_s: 120.0        # waiting for pre-arm / EKF (only with auto_arm_takeoff)
  odometry_timeout_s: 0.5         # stale odometry: brake at once ...
  scan_timeout_s: 0.6             # ... stale LiDAR: the same ...
  hold_after_stale_s: 2.0         # ... and still stale after this: ask the autopilot to hold
  arrive_radius_m: 1.0
  on_arrival: hold                # at the last waypoint: hold | land | return (fly back to
                                  # above the start with avoidance, then land, like RTL)
  reengage_after_pilot: false     # never take control back from the pilot
  reengage_after_link_loss: false
  # false: found airborne in OFFBOARD/GUIDED at start (ArduPilot stays in GUIDED after a run
  # of ours that was killed; systemd restarts it 3 s later), we fly only once you select the
  # mode again. true would take that vehicle over at once.
  fly_if_offboard_at_start: false
  limits:
    speed_max_m_s: 1.5            # hard clamp on every setpoint, whatever the planner says
    vertical_speed_max_m_s: 0.5
    alt_min_m: 1.0
    alt_max_m: 6.0                # keep below the canopy
    geofence_radius_m: 80.0       # around where the mission starts
    guard_clearance_m: 0.8        # raw scan hit closer than this: back away

planner:
  kind: scp_svgd                  # mppi | scp | scp_svgd
  cost:
    speed_max_m_s: 1.5
    vehicle_radius_m: 0.4         # half the prop-tip to prop-tip span
    safety_margin_m: 0.4

perception:
  memory_s: 30.0                  # forget a trunk this long after it was last seen (the default;
                                  # a short memory reopens pockets the vehicle backed out of)
  max_points: 20000               # cap on remembered points (newest kept)
  grid_resolution_m: 0.1          # distance-field cell; also the memory voxel
  grid_half_size_m: 15.0          # field covers +- this around the vehicle (> LiDAR range)
  shadow_depth_m: 0.6             # behind each hit this deep counts as solid (0 = off)
  see_through_margin_m: 0.3       # a beam must pass this far beyond a point to forget it

rates:
  planner_hz: 10.0
  setpoint_hz: 20.0               # PX4 needs > 2 Hz, ArduPilot at least 1 Hz
  status_hz: 1.0
  planner_step_max_s: 0.3

control:
  # true: send a yaw rate (type_mask 0x05C7) that turns the nose into the direction of travel,
  # rate = gain * heading error, at most yaw_rate_max_rad_s, none below yaw_min_speed_m_s.
  # false: yaw ignored (PX4 keeps its heading; ArduPilot Copter turns into the travel itself).
  face_travel: false
  yaw_gain_1_s: 1.5
  yaw_rate_max_rad_s: 1.0
  yaw_min_speed_m_s: 0.2
  guard_window_s: 0.3             # raw hits this recent feed the minimum-clearance guard
  scan_assembly_window_s: 0.1     # fine-mode OBSTACLE_DISTANCE parts this close = one revolution
  prestream_factor: 1.3           # stream setpoints 1.3 x the autopilot's minimum before OFFBOARD
  release_wait_s: 3.0             # on exit, wait up to this long for the hold mode to be confirmed

logging:
  dir: /var/log/scp-companion
  format: jsonl                   # jsonl | csv
  level: INFO
  scan_interval_s: 0.5            # at most one scan record per 0.5 s (0 = all)
  odometry_interval_s: 0.1
