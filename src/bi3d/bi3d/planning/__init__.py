"""ROS-free bimanual motion planning: IK, collision world, OMPL RRTConnect, time parameterisation.

planner_node calls ``BimanualPlanner(PlannerConfig(...)).plan(q14, fingers4, keypose, objects)``.
"""

from bi3d.planning.collision_world import CollisionWorld, Contact
from bi3d.planning.config import PlannerConfig
from bi3d.planning.ik import IKFailure, IKSolution, PandaIK
from bi3d.planning.planner import BimanualPlanner, PlanResult, PlanStatusCode, PlanTiming

__all__ = [
    "BimanualPlanner",
    "CollisionWorld",
    "Contact",
    "IKFailure",
    "IKSolution",
    "PandaIK",
    "PlanResult",
    "PlanStatusCode",
    "PlanTiming",
    "PlannerConfig",
]
