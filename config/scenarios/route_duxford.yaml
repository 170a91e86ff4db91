# A closed route over real coordinates: a UAV circuit of about 20 minutes around Duxford
# airfield (Cambridgeshire, UK; aerodrome reference point about 52.0906 N, 0.1319 E, WGS-84),
# flown with coordinated turns, climbs, descents and speed changes under the route's limits,
# and back over the start. Waypoints are geodetic (WGS-84 latitude, longitude, ellipsoidal
# height); yaw is the paper's (counter-clockwise from North: 120 deg = heading 240, runway 24).
name: route_duxford
description: "Closed 20-minute UAV route around Duxford airfield: turns, climbs, speed changes over WGS-84"
origin: {lat_deg: 52.0906, lon_deg: 0.1319, h_m: 150.0}   # the start, over the airfield
initial: {yaw_deg: 120.0, pitch_deg: 0.0, roll_deg: 0.0, speed_mps: 25.0}
imu_rate_hz: 100          # IMU sample rate [Hz], 1 .. 2000
truth_rate_hz: 100        # ground-truth rate [Hz], must divide imu_rate_hz
gravity_model: wgs84
earth_rate: true
joins: smooth             # every rate and acceleration change blended over transition_s (2 s)
imu_errors: tactical
gnss:                     # a single-frequency receiver (gnss/fix, gnss/vel; README: robot_localization)
  rate_hz: 10
  latency_s: 0.1          # stamps 100 ms after the measurement
  position_sigma_h_m: 0.5
  position_sigma_v_m: 1.0
  position_gm_sigma_h_m: 1.0          # slow errors (atmosphere, multipath), correlation time below
  position_gm_sigma_v_m: 2.0
  position_gm_time_constant_s: 60
  velocity_sigma_h_mps: 0.05
  velocity_sigma_v_mps: 0.1
  antenna_lever_arm_m: [0.2, 0.0, 0.15]   # antenna on the fuselage top, base_link FLU
  outages: [{start_s: 600, end_s: 630}]   # 30 s without a fix (jamming): the INS alone
segments:
  - {type: hold, duration_s: 10}                      # straight and level over the field
  - type: route
    name: circuit
    legs: geodesic            # geodesic | rhumb
    bank_max_deg: 30          # coordinated turns at this bank at most
    roll_rate_max_dps: 15
    pitch_max_deg: 8
    pitch_rate_max_dps: 2
    vertical_speed_max_mps: 3
    accel_max_mps2: 0.5       # speed changes along the path
    waypoints:
      - {lat_deg: 52.0745, lon_deg: 0.0953, h_m: 250.0}                  # south-west, climbing
      - {lat_deg: 52.0472, lon_deg: 0.1226, h_m: 300.0, speed_mps: 28.0}  # south
      - {lat_deg: 52.0550, lon_deg: 0.1928, h_m: 300.0}                  # south-east
      - {lat_deg: 52.0979, lon_deg: 0.2123, h_m: 220.0, speed_mps: 22.0}  # north-east, descending
      - {lat_deg: 52.1252, lon_deg: 0.1538, h_m: 200.0}                  # north
      - {lat_deg: 52.1096, lon_deg: 0.0992, h_m: 180.0, speed_mps: 25.0}  # north-west
      - {lat_deg: 52.0906, lon_deg: 0.1319, h_m: 150.0}                  # back over the start
