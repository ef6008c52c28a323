# recorder_node: records the stack into a rosbag2 MCAP bag folder (docs/bags.md).
# Run: ros2 run ehservo_ros recorder_node --ros-args --params-file config/recorder.yaml
recorder_node:
  ros__parameters:
    output_dir: bags              # the bag folder is created in here
    bag_name: ''                  # '' = rosbag2_YYYY_MM_DD-HH_MM_SS; an existing name gets _1, _2 ...
    topics: [/joint_states, /valve_command, /reference, /setpoint, /clock, /diagnostics,
             /reference_replan]
    # one type per topic; '' = the stack's type for a stack topic, else the ROS graph's
    types: [sensor_msgs/msg/JointState, std_msgs/msg/Float64,
            trajectory_msgs/msg/JointTrajectory, std_msgs/msg/Float64,
            rosgraph_msgs/msg/Clock, diagnostic_msgs/msg/DiagnosticArray,
            sensor_msgs/msg/JointState]
    chunk_size: 262144            # [bytes] ~1 s of the 1 kHz stack; kill -9 loses at most this
    compression: none             # none | zstd | lz4 (MCAP chunk compression)
    qos_depth: 1000               # reliable keep-last depth: 1 s of backlog at 1 kHz
    time_source: receive          # receive (node clock; sim time with use_sim_time) | header
    clock_topics: [/clock, /joint_states]  # sim time: log time = newest /clock or state stamp
    reorder_window: 0.05          # [s] sim time: written in publication order, held this long
    config_files: ['']            # parameter files of the run to store ('' entries are ignored)
    command_line: ''              # '' = this process's command line
    diagnostics_period: 1.0       # [s]
    discovery_period: 0.2         # [s]
    take_mode: poll               # poll: drain all subscriptions every poll_period (cheap) | callback
    poll_period: 0.005            # [s] steady clock; depth 1000 leaves 1 s of slack at 1 kHz
    wait_publishers: ['']         # 'topic=count': True on ready_topic once matched with them all
    ready_topic: '~/ready'        # std_msgs/Bool, transient local (the lockstep plant waits for it)
    transient_local_topics: ['']  # subscribed transient local: publishers' history too (ehservo run: the loop topics)
    use_sim_time: false           # true in lockstep: log time = /clock
