# The default scenario: every motion type of the seed paper chained, about two minutes of
# UAV flight at 100 Hz. Units are in the key names; angles are the paper's 3-1-2 Euler
# angles (yaw counter-clockwise from North, pitch nose up, roll right wing down).
name: default
description: "Every motion type: accelerate, hold, coordinated turn, flat turn, climb, coning, paddling, precession, custom"
origin: {lat_deg: 45.78, lon_deg: 126.68, h_m: 150.0}   # geodetic, WGS-84 ellipsoidal height
initial: {yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: 0.0, speed_mps: 0.0}
imu_rate_hz: 100          # IMU sample rate [Hz], 1 .. 2000
truth_rate_hz: 100        # ground-truth rate [Hz], must divide imu_rate_hz
gravity_model: wgs84      # wgs84 (Somigliana normal gravity) | paper (eq. 19)
earth_rate: true          # include Earth rotation (REP-145 gyros measure it)
joins: smooth             # smooth: every rate and acceleration change blended over the segment's
                          # transition_s (default 2 s), C3 rates | instant: steps, as in the paper
body_axes: flu            # how body vectors in custom segments are typed: flu | rfu
imu_errors: tactical      # ideal | navigation | tactical | industrial_mems | consumer_mems | {preset:, gyro:, accel:}
segments:
  - {type: accelerate, duration_s: 20, accel_mps2: 0.75}               # 0 -> 15 m/s along the nose
  - {type: hold, duration_s: 5}                                       # uniform motion
  - {type: turn, bank_deg: 25, roll_rate_dps: 10, heading_change_deg: 90}   # right turn (eq. 3-5)
  - {type: flat_turn, yaw_rate_dps: 9, heading_change_deg: 45}       # yaw-only vehicle turn, left
  - {type: pitch, pitch_deg: 8, pitch_rate_dps: 4, height_change_m: 30}     # climb and level off (eq. 6-8)
  - {type: hold, duration_s: 5}
  - {type: coning, duration_s: 15, cone_angle_deg: 1.0, frequency_hz: 1.0}  # eq. 9
  - {type: coning, duration_s: 10, cone_angle_deg: 1.0, frequency_hz: 1.0, model: classical}
  - {type: hold, duration_s: 2}
  - {type: paddling, duration_s: 15, angle_deg: 1.0, frequency_hz: 1.0, amplitude_m: 0.01}   # eq. 10
  - {type: coning_precession, duration_s: 10, cone_angle_deg: 1.0, frequency_hz: 1.0, precession_rate_rad_s: 0.01}  # eq. 11
  - type: custom                         # Euler-angle rates [deg/s] and accelerations [m/s^2]
    duration_s: 10
    euler_rates_dps:
      yaw: {constant: 2.0}
      roll: {sines: [{amplitude: 5.0, frequency_hz: 0.5, phase_deg: 0.0}]}
    accel_mps2:
      frame: body                        # body (axes as body_axes says) | nav (ENU)
      x: {sines: [{amplitude: 0.5, frequency_hz: 0.25}]}
  - {type: hold, duration_s: 3}
