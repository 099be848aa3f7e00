import pytest

from bi3d.policy.config import (
    ConfigError,
    DenoiserConfig,
    DiffusionConfig,
    PolicyConfig,
    VisionConfig,
    preset,
)


def test_presets_and_round_trip():
    cpu, paper = preset("cpu"), preset("paper")
    assert (
        cpu.vision.image_size,
        cpu.vision.context_tokens,
        cpu.denoiser.width,
        cpu.denoiser.layers,
    ) == (128, 256, 120, 4)
    assert (
        paper.vision.image_size,
        paper.vision.context_tokens,
        paper.denoiser.width,
        paper.denoiser.layers,
    ) == (256, 1024, 192, 6)
    for cfg in (cpu, paper, PolicyConfig(num_arms=1, single_arm="left")):
        assert PolicyConfig.from_dict(cfg.to_dict()) == cfg


def test_validation_messages_say_how_to_fix():
    with pytest.raises(ConfigError, match="multiple of 6"):
        DenoiserConfig(width=64, heads=4)
    with pytest.raises(ConfigError, match="choose 'small_cnn' or 'mobilenet_v2'"):
        VisionConfig(backbone="resnet")
    with pytest.raises(ConfigError, match="does not fit objective"):
        DiffusionConfig(objective="ddpm", sampler="flow")
    with pytest.raises(ConfigError, match="context_tokens"):
        VisionConfig(image_size=16, context_tokens=1000)
    with pytest.raises(ConfigError, match="num_arms"):
        PolicyConfig(num_arms=3)
    with pytest.raises(ConfigError, match="unknown keys"):
        PolicyConfig.from_dict({"vision": {"imagesize": 3}})
    with pytest.raises(ConfigError, match="unknown preset"):
        preset("gpu")
