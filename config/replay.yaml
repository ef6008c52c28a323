# replay_node: republishes a bag with its recorded timing (docs/bags.md).
# Run: ehservo replay BAG [--rate 2] ... or
#      ros2 run ehservo_ros replay_node --ros-args --params-file config/replay.yaml -p bag:=BAG
replay_node:
  ros__parameters:
    bag: ''                       # bag folder (or .mcap file) to replay; required
    rate: 1.0                     # time scale: 2.0 = twice as fast
    start_offset: 0.0             # [s] skip this much of the bag's start
    topics: ['']                  # topics to replay ('' entries ignored; none = all)
    loop: false                   # start again at the end
    publish_clock: false          # publish /clock from the bag's log time (for use_sim_time nodes)
    clock_period: 0.01            # [s] of bag time between /clock messages
    qos_depth: 1000               # reliable keep-last depth of the publishers
    wait_for_subscribers: 0.0     # [s] wait this long for a subscriber on every topic first
    settle_time: 0.3              # [s] then this long, for the subscribers to match too
    exit_at_end: true             # stop the node when the bag is done (unless loop)
