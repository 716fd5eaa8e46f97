# Parameters of the two nodes (every one is described in msg_schemas/interfaces.json).
# Use:  ros2 run trailer_planner_ros trailer_planner --ros-args --params-file params.yaml
# The /** prefix matches the nodes in any namespace.
/**/trailer_planner:
  ros__parameters:
    use_sim_time: true          # follow trailer_simulator's /clock
    trailers: 2                 # read-only: n
    hitch_length: 1.0           # m
    mode: gentle                # gentle | minimal
    duration: 0.0               # s; 0 = shortest within the limits
    max_speed: 1.0              # m/s
    max_yaw_rate: 1.0           # rad/s
    command_rate: 100.0         # Hz
    frame_id: odom
    goal: [0.0, 1.0, 0.0, 0.7853981633974483, 2.356194490192345]   # paper's zeta_T
    replan_threshold: 0.02      # m, rad
    goal_tolerance: 0.0001      # m, rad; 0 = no final correction
    stale_timeout: 0.5          # s
    planning_time_limit: 120.0  # s; a safety net, the budget fixes the plan
    planning_budget: default    # search budget: default, quick or thorough
    planning_process: true      # read-only: plan in a worker process

/**/trailer_simulator:
  ros__parameters:
    trailers: 2
    hitch_length: 1.0
    initial_configuration: [0.0, 0.0, 0.0, 0.0, 0.7853981633974483]   # paper's Figure 1
    publish_rate: 100.0         # Hz (simulated time)
    command_timeout: 0.5        # s
    noise: 0.0                  # m, rad (standard deviation)
    real_time_factor: 1.0
    publish_clock: true
    step: 0.001                 # s
    measurement_delay: 0.05     # s
    lockstep_period: 0.0        # s; 0 = off
    frame_id: odom
