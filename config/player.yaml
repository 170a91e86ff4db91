# Parameters of the player node (ros2 run trajgen_ros player --ros-args --params-file
# config/player.yaml -p bag:=PATH). Every value below is the default; all are read once at start-up.
player:
  ros__parameters:
    bag: ""                       # the rosbag2 bag to play: a folder, or one .mcap / .db3 file; required; default: ""
    rate: 1.0                     # [-] bag s per wall s: 1 real time, k > 1 k times faster, 0 as fast as reliable subscribers acknowledge (no loss); 0 .. 10000; default: 1.0
    publish_clock: false          # publish rosgraph_msgs/Clock on /clock (a /clock in the bag is never replayed); default: false
    loop: false                   # play again and again, each pass later by its length (time never runs backwards); default: false
    start_offset_s: 0.0           # [s] start this far into the bag, from its first message; default: 0.0
    duration_s: 0.0               # [s] play this much of the bag; 0 = to its end; default: 0.0
    # topics to play (recorded names); [] = every topic of the bag; default: []
    topics: []
    rebase_stamps: false          # move every time (bag times, header stamps, /clock) so the first message played is at start_time; default: false
    start_time: 0.0               # [s] with rebase_stamps: ROS time of the first message played; default: 0.0
    qos_depth: 0                  # [messages] history of the reliable volatile publishers: 0 = keep all (a lagging reliable subscriber slows playback), N = keep the last N; rate 0 always keeps all; default: 0
    exit_when_done: true          # exit with status 0 when the bag has been played; default: true
    discovery_s: 3.0              # [s] with wait_for_subscriptions 0: discovery window from the start, then play once every subscription the graph shows has matched, 0 .. 600; default: 3.0
    wait_for_subscriptions: 0     # [subscriptions] instead: start once this many, summed over the played (not latched) topics, have matched; default: 0
    wait_timeout_s: 30.0          # [s] longest wait for them, then play anyway with a warning; 0 = forever; default: 30.0
