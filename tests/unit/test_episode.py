import pytest

from bi3d.codes import (
    EpisodeErrorCode,
    EvaluatorErrorCode,
    Failure,
    PlanStatusCode,
    PolicyErrorCode,
    Stage,
)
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
    ep.fail(PlanStatusCode.NO_PATH, "planner failed")
    assert ep.state == EpisodeState.IDLE and ep.failure is None
    ep.start("push_box", 0, 0, "push the box", index=1)
    ep.fail(PlanStatusCode.NO_PATH, "planner failed")
    assert ep.state == EpisodeState.ERROR and ep.error == "planner failed"
    ep.fail(EpisodeErrorCode.STEP_TIMEOUT, "later")  # an ended episode keeps its cause
    assert ep.failure == Failure(Stage.PLANNER, PlanStatusCode.NO_PATH, "planner failed")
    ep.start("push_box", 0, 1, "push the box", index=2)
    assert ep.failure is None and ep.error_code == EpisodeErrorCode.NONE


def test_failure_code_names_the_stage_and_the_status_code():
    """What sim_bridge_node publishes: its own codes as they are, any policy or planner
    failure as UPSTREAM_FAILURE, while the episode keeps the upstream code."""
    cases = [(EpisodeErrorCode.STEP_TIMEOUT, Stage.SIM, EpisodeErrorCode.STEP_TIMEOUT),
             (PlanStatusCode.IK_FAILED, Stage.PLANNER, EpisodeErrorCode.UPSTREAM_FAILURE),
             (PolicyErrorCode.INVALID_CHECKPOINT, Stage.POLICY,
              EpisodeErrorCode.UPSTREAM_FAILURE)]
    for code, stage, published in cases:
        ep = Episode()
        ep.start("push_box", 0, 0, "push the box", index=1)
        ep.fail(code, "text")
        assert (ep.failure.stage, ep.failure.code, ep.error_code) == (stage, code, published)
        assert type(ep.failure.code) is type(code)


def test_fail_refuses_what_is_no_episode_code():
    ep = Episode()
    ep.start("push_box", 0, 0, "push the box", index=1)
    with pytest.raises(TypeError, match="no stage's code"):
        ep.fail(2, "a bare int loses which stage failed")
    with pytest.raises(ValueError, match="evaluator"):
        ep.fail(EvaluatorErrorCode.EPISODE_TIMEOUT, "the evaluator's own")
    with pytest.raises(ValueError, match="not a failure"):
        ep.fail(PlanStatusCode.NONE, "")
    assert ep.running


def test_bad_step_limit_says_how_to_fix_it():
    with pytest.raises(ValueError, match=r"give 1\.\.1000"):
        Episode(step_limit=0)
