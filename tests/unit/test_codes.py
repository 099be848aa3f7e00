"""bi3d.codes: the enums equal the bi3d_msgs constants the core ships (parsed as plain text,
no ROS), member for member in both directions, and a Failure keeps its stage's code."""

from __future__ import annotations

import re
from enum import IntEnum

import pytest

from bi3d import codes
from bi3d.codes import EpisodeState, Failure, PlanStatusCode, PolicyErrorCode, Stage
from bi3d.data.bags import interface_dir
from bi3d.types import Attachment

# (message, constant prefix) -> the enum whose member names are the constants' names
# without that prefix. Every constant of every shipped .msg must be covered.
ENUMS: dict[tuple[str, str], type[IntEnum]] = {
    ("EpisodeStatus", "STATE_"): EpisodeState,
    ("EpisodeStatus", ""): codes.EpisodeErrorCode,
    ("PlanStatus", ""): PlanStatusCode,
    ("PolicyStatus", "STATE_"): codes.PolicyState,
    ("PolicyStatus", ""): PolicyErrorCode,
    ("SceneObject", "ATTACHED_"): Attachment,
}
CONSTANT = re.compile(r"^\s*(?:u?int\d+|byte|char)\s+([A-Z][A-Z0-9_]*)\s*=\s*(-?\d+)\s*$")


def msg_constants() -> dict[str, dict[str, int]]:
    """Constants of every shipped .msg file: {message: {NAME: value}}."""
    out: dict[str, dict[str, int]] = {}
    for path in sorted((interface_dir() / "msg").glob("*.msg")):
        for line in path.read_text().splitlines():
            match = CONSTANT.match(line.split("#", 1)[0])
            if match:
                out.setdefault(path.stem, {})[match[1]] = int(match[2])
    return out


def split_by_enum(constants: dict[str, dict[str, int]]) -> dict[type[IntEnum], dict[str, int]]:
    """{enum: {member name: value}} as the messages define them; longest prefix wins."""
    out: dict[type[IntEnum], dict[str, int]] = {enum: {} for enum in ENUMS.values()}
    for msg, names in constants.items():
        for name, value in names.items():
            prefixes = [p for (m, p) in ENUMS if m == msg and name.startswith(p)]
            assert prefixes, f"{msg}.{name} has no enum in bi3d.codes / bi3d.types"
            enum = ENUMS[(msg, max(prefixes, key=len))]
            out[enum][name.removeprefix(max(prefixes, key=len))] = value
    return out


def test_the_parser_reads_the_shipped_definitions():
    constants = msg_constants()
    assert constants["PlanStatus"]["IK_FAILED"] == 2  # known anchors: the parse is not empty
    assert constants["EpisodeStatus"]["STATE_STEP_LIMIT"] == 3
    assert set(constants) >= {"EpisodeStatus", "PlanStatus", "PolicyStatus", "SceneObject"}


@pytest.mark.parametrize("enum", sorted(set(ENUMS.values()), key=lambda e: e.__name__))
def test_every_constant_equals_the_enum_member_of_its_name_and_vice_versa(enum):
    defined = split_by_enum(msg_constants())[enum]
    assert {m.name: int(m) for m in enum} == defined


def test_each_stage_reports_in_its_own_enum():
    assert dict(codes.STAGE_CODES) == {
        Stage.POLICY: PolicyErrorCode, Stage.PLANNER: PlanStatusCode,
        Stage.SIM: codes.EpisodeErrorCode, Stage.EVALUATOR: codes.EvaluatorErrorCode}
    for enum in codes.STAGE_CODES.values():  # what to_code falls back to, and what is no failure
        assert enum.NONE == 0 and enum["UNKNOWN"] == 99


def test_failure_keeps_the_stage_and_its_code():
    f = Failure.of(PlanStatusCode.GOAL_IN_COLLISION, "left arm in the table")
    assert (f.stage, f.code, f.label) == (Stage.PLANNER, PlanStatusCode.GOAL_IN_COLLISION,
                                          "planner:GOAL_IN_COLLISION")
    assert Failure.from_dict(f.to_dict()) == f
    assert f.to_dict() == {"stage": "planner", "code": "GOAL_IN_COLLISION",
                           "text": "left arm in the table"}
    # the same value in another stage's enum is another failure
    assert Failure.of(PolicyErrorCode.MISSING_CHECKPOINT) != Failure.of(PlanStatusCode(2))


def test_failure_refuses_a_code_that_would_lose_its_meaning():
    with pytest.raises(TypeError, match="PlanStatusCode"):
        Failure(Stage.PLANNER, PolicyErrorCode.MISSING_CHECKPOINT)
    with pytest.raises(TypeError, match="PlanStatusCode"):
        Failure(Stage.PLANNER, 2)
    with pytest.raises(ValueError, match="NONE is not a failure"):
        Failure(Stage.SIM, codes.EpisodeErrorCode.NONE)


def test_unknown_values_map_to_unknown_and_names_to_a_default():
    assert codes.to_code(PlanStatusCode, 3) is PlanStatusCode.GOAL_IN_COLLISION
    assert codes.to_code(PlanStatusCode, 42) is PlanStatusCode.UNKNOWN
    assert codes.name_of(EpisodeState, 3) == "STEP_LIMIT" and codes.name_of(EpisodeState, 42) == "?"


def test_ended_states():
    assert {s for s in EpisodeState if s.ended} == codes.ENDED_STATES == {
        EpisodeState.SUCCESS, EpisodeState.STEP_LIMIT, EpisodeState.ERROR}
