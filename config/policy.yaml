# bi3d_policy_node (scripts/run_node.sh policy --ros-args --params-file config/policy.yaml)
# The defaults, in the standard ROS 2 parameter file format; scripts/run_stack.sh sets the
# checkpoint with -p checkpoint:=... after this file. checkpoint, device and strict_tasks
# can also be changed while it runs.
/bi3d/policy:
  ros__parameters:
    checkpoint: ""        # path of the policy checkpoint (.pt)
    device: cpu           # torch device (cpu, cuda:0)
    threads: 1            # torch CPU threads (one: OpenMP spin-waits on a loaded 2-core box)
    candidates: 0         # keypose pairs per observation, medoid answered (0: checkpoint's)
    depth_near: 0.01      # cameras' clip planes, m: depth outside is refused
    depth_far: 5.0
    strict_tasks: false   # refuse observations of tasks the checkpoint was not trained on
    autostart: true       # configure and activate at start
    use_sim_time: false
