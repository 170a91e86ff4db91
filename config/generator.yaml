# Parameters of the generator node (ros2 run trajgen_ros generator --ros-args --params-file
# config/generator.yaml). Every value below is the default; all are read once at start-up.
generator:
  ros__parameters:
    scenario: default             # scenario file path, or a shipped name (config/scenarios/<name>.yaml); default: default
    imu_rate_hz: 0.0              # [Hz] IMU sample rate, 1 .. 2000; 0 = the scenario's; default: 0.0
    truth_rate_hz: 0.0            # [Hz] ground-truth rate, must divide the IMU rate; 0 = the scenario's; default: 0.0
    time_scale: 1.0               # [-] simulation s per wall s: 1 real time, k > 1 k times faster, 0 as fast as reliable subscribers keep up (no loss); 0 .. 10000; default: 1.0
    publish_clock: false          # publish rosgraph_msgs/Clock on /clock (for use_sim_time consumers); default: false
    start_time: 0.0               # [s] ROS time of the scenario start (stamps = start_time + t), 0 .. 2^31-1; default: 0.0
    loop: false                   # play the scenario again and again (stamps keep increasing); default: false
    exit_when_done: true          # exit with status 0 when the scenario has been played; default: true
    inversion: exact              # IMU increments: exact | one_plus_previous | traditional; default: exact
    ideal: false                  # switch every sensor error off (trajgen generate --ideal); default: false
    imu_errors: ""                # sensor error preset overriding the scenario's: ideal | navigation | tactical | industrial_mems | consumer_mems; "" = the scenario's; default: ""
    seed: 0                       # [-] seed of the error model's random generator, >= 0; default: 0
    max_cost_s: 120.0             # [s] refuse a scenario whose estimated computation (on the reference machine) exceeds this, > 0; default: 120.0
    map_frame: map                # frame of ground_truth/odom (ENU tangent plane at the origin); default: map
    base_frame: base_link         # body frame (FLU), odometry child frame; default: base_link
    imu_frame: imu_link           # frame of imu/data_raw, imu/delta_theta, imu/delta_velocity; default: imu_link
    gnss_frame: gnss_link         # frame of gnss/fix, gnss/vel (the antenna; only with a scenario gnss: section); default: gnss_link
    qos_depth: 0                  # [messages] history of the reliable stream publishers: 0 = keep all (a lagging reliable subscriber slows the stream, nothing lost); N = keep the last N (it loses the oldest instead), 0 .. 1e6; time_scale 0 always keeps all; default: 0
    publish_tf: true              # /tf map->base_link, the ground truth (needs tf2_msgs); false with robot_localization, whose EKF publishes odom->base_link; default: true
    publish_tf_static: true       # latched /tf_static base_link->imu_link (the IMU mount) and, with a receiver, base_link->gnss_link (needs tf2_msgs; independent of publish_tf); default: true
    discovery_s: 3.0              # [s] with wait_for_subscriptions 0: discovery window from the start, then play once every subscription the graph shows on the data topics has matched (Fast DDS may take ~3 s to discover a participant), 0 .. 600; default: 3.0
    wait_for_subscriptions: 0     # [subscriptions] instead: start once this many, summed over the 5 data topics, have matched; 0 = use the discovery window; default: 0
    wait_timeout_s: 30.0          # [s] longest wait for them, then play anyway with a warning; 0 = forever; default: 30.0
