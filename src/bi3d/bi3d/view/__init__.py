"""Looking at episodes (ROS-free): ``bi3d_view BAG`` logs a recorded bag to Rerun.

Modules: rerun_bag (bag -> Rerun entities, the ``bi3d_view`` CLI), cloud (depth
back-projection and the fused point cloud, numpy), robot_model (every Panda link's pose from
a joint state, collision meshes), screenshot (the web viewer in headless Chromium).
rerun-sdk is the optional extra ``view``: only rerun_bag and screenshot's caller need it.
"""
