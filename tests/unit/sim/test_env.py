import pytest

from bi3d.sim.config import CameraConfig, SceneConfig
from bi3d.sim.env import BimanualSim
from bi3d.types import CAMERA_NAMES


def test_facade_reset_observe_expert():
    sim = BimanualSim(SceneConfig(cameras=CameraConfig(image_size=128)))
    try:
        with pytest.raises(ValueError, match="valid tasks"):
            sim.reset("nope", 0, 0)
        instr = sim.reset("lift_tray", 1, 2)
        obs = sim.observation("ep", 0)
        assert obs.instruction == instr and obs.task == "lift_tray" and obs.variation == 1
        assert [c.name for c in obs.cameras] == list(CAMERA_NAMES)
        assert obs.joint_state.positions.shape == (18,) and obs.objects
        assert not sim.success()
        demo = sim.expert_demo("lift_tray", 1, 2)
        assert demo.success and sim.success()
    finally:
        sim.close()
