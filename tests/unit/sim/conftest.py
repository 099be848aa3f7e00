"""Shared fixtures: one expert (scene + IK client) per test module keeps tests fast."""

from __future__ import annotations

import pytest

from bi3d.sim.config import CameraConfig, SceneConfig
from bi3d.sim.expert import Expert
from bi3d.sim.scene import BimanualScene


@pytest.fixture(scope="module")
def scene():
    s = BimanualScene(SceneConfig(cameras=CameraConfig(image_size=128)))
    yield s
    s.close()


@pytest.fixture(scope="module")
def expert():
    e = Expert(BimanualScene(SceneConfig(cameras=CameraConfig(image_size=128))))
    yield e
    e.close()
