# Parameters of the recorder node (ros2 run trajgen_ros recorder --ros-args --params-file
# config/recorder.yaml). Every value below is the default; all are read once at start-up.
recorder:
  ros__parameters:
    # (/tf and /tf_static are left out with a warning when tf2_msgs is not installed)
    # topics to record: a known name (these) or name:pkg/msg/Type; default: the list below
    topics: [trajgen/metadata, /clock, imu/data_raw, imu/delta_theta, imu/delta_velocity, ground_truth/odom, ground_truth/fix, ins/odom, ins/fix, gnss/fix, gnss/vel, /tf, /tf_static]
    output: ""                    # bag folder to create, must not exist; "" = trajgen_<YYYY_MM_DD-HH_MM_SS> in the working directory; default: ""
    storage: mcap                 # rosbag2 storage plugin: mcap | sqlite3 (bag format version 9); default: mcap
    stop_when_publishers_gone: true   # close the bag and exit 0 once every publisher of the topics has left (after one was seen) and end_quiet_s passed without a message; default: true
    end_quiet_s: 0.5              # [s] quiet time before closing after the publishers left, 0 .. 3600; default: 0.5
    flush_interval_s: 1.0         # [s] the most a crash (SIGKILL, power loss) loses: every flush_interval_s / 2 the chunk / transaction is closed, the file synced and metadata.yaml rewritten; `trajgen reindex BAG` completes a killed bag; 0 < .. <= 3600; default: 1.0
    max_bag_duration_s: 0.0       # [s] split the bag into files of at most this span of receive times (rosbag2 --max-bag-duration); 0 = no split by duration; 0 .. 1e9; default: 0.0
    max_bag_size_mb: 0.0          # [MB] split the bag into files of about this size (10^6 bytes; rosbag2 --max-bag-size); 0 = no split by size; 0 .. 1e9; default: 0.0
