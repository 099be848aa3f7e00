import pytest

from bi3d.eval.episode import Episode, EpisodeState


def test_episode_ends_on_success_or_step_limit():
    ep = Episode(step_limit=3)
    ep.start("lift_tray", 1, 7, "lift the tray", index=1)
    assert ep.episode_id == "lift_tray-v1-s7-1" and ep.running
    assert ep.advance(False) == EpisodeState.RUNNING
    assert ep.advance(True) == EpisodeState.SUCCESS
    with pytest.raises(RuntimeError, match="has ended"):
        ep.advance(False)
    ep.start("lift_tray", 1, 8, "lift the tray", index=2)
    states = [ep.advance(False) for _ in range(3)]
    assert states[-1] == EpisodeState.STEP_LIMIT and ep.step == 3


def test_failure_ends_a_running_episode_only():
    ep = Episode()
    ep.fail("planner failed")
    assert ep.state == EpisodeState.IDLE
    ep.start("push_box", 0, 0, "push the box", index=1)
    ep.fail("planner failed")
    assert ep.state == EpisodeState.ERROR and ep.error == "planner failed"


def test_bad_step_limit_says_how_to_fix_it():
    with pytest.raises(ValueError, match=r"give 1\.\.1000"):
        Episode(step_limit=0)
