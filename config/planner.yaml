# planner_node (scripts/run_node.sh planner --ros-args --params-file config/planner.yaml)
# The defaults, in the standard ROS 2 parameter file format. time_budget,
# checking_resolution, velocity_scaling and goal_separation can also be changed while it runs
# (ros2 param set /bi3d/planner time_budget 5.0).
/bi3d/planner:
  ros__parameters:
    time_budget: 2.0           # s of RRTConnect search before NO_PATH
    checking_resolution: 0.04  # rad between collision checks along a motion
    velocity_scaling: 0.5      # fraction of the Panda velocity limits
    seed: 0                    # OMPL, IK restarts, shortcutting (process-wide: start only)
    goal_separation: 0.05      # m the hands' targets may move apart where only the arms meet
    require_observation: true  # plan only from the Observation a keypose answers
    pending_timeout: 10.0      # s a keypose waits for its observation
    use_sim_time: false
    sim_bridge_node: sim_bridge
    peer_grace: 0.5
    liveness_period: 0.5
