"""The study's questionnaires: the paper's items, 5 anchors each, and answer validation."""

from __future__ import annotations

import pytest

from study.questionnaires import (
    ANCHORS,
    CONDITIONS,
    LIKERT,
    QUESTIONNAIRES,
    AnswerError,
    get_questionnaire,
    validate_answers,
)

ITEMS = {
    "demo_interface": ["comfortable_interaction", "intuitive_drawing", "liked_environments"],
    "evaluation": ["q1_comfort", "q2_unpleasant_closeness", "q3_preference_reflected"],
    "real_robot": ["q1_comfort", "q2_unpleasant_closeness", "q3_preference_reflected",
                   "q4_like_simulation"],
}
PER_CONDITION = {"demo_interface": False, "evaluation": True, "real_robot": True}


def complete(qid: str, score: int = 3) -> dict[str, int]:
    return dict.fromkeys(ITEMS[qid], score)


def test_the_three_questionnaires_exist() -> None:
    assert set(QUESTIONNAIRES) == set(ITEMS)
    for qid, q in QUESTIONNAIRES.items():
        assert q.id == qid and q.title
        assert [i.id for i in q.items] == ITEMS[qid]
        assert q.per_condition is PER_CONDITION[qid]


@pytest.mark.parametrize("qid,item,words", [
    ("demo_interface", "comfortable_interaction", ["interaction", "comfortable"]),
    ("demo_interface", "intuitive_drawing", ["drawing", "intuitive"]),
    ("demo_interface", "liked_environments", ["liked", "environments"]),
    ("evaluation", "q1_comfort", ["comfortable"]),
    ("evaluation", "q2_unpleasant_closeness", ["unpleasantly close"]),
    ("evaluation", "q3_preference_reflected", ["reflected", "preferences"]),
    ("real_robot", "q1_comfort", ["comfortable", "real robot"]),
    ("real_robot", "q2_unpleasant_closeness", ["unpleasantly close", "real robot"]),
    ("real_robot", "q3_preference_reflected", ["reflected", "preferences", "real robot"]),
])
def test_items_say_what_the_paper_asks(qid: str, item: str, words: list[str]) -> None:
    text = QUESTIONNAIRES[qid].item(item).text
    for w in words:
        assert w in text.lower() or w in text, (item, text)


def test_conditions_are_the_evaluation_conditions() -> None:
    assert CONDITIONS == ("own_policy", "dwa", "social_cost")


@pytest.mark.parametrize("qid", list(ITEMS))
def test_every_item_has_five_anchor_texts(qid: str) -> None:
    assert LIKERT == (1, 2, 3, 4, 5)
    for item in QUESTIONNAIRES[qid].items:
        assert len(item.anchors) == 5 == len(LIKERT)
        assert all(isinstance(a, str) and a.strip() for a in item.anchors)
        assert len(set(item.anchors)) == 5
        assert item.anchors == ANCHORS
    assert ANCHORS[0] == "strongly disagree" and ANCHORS[-1] == "strongly agree"


@pytest.mark.parametrize("qid", list(ITEMS))
def test_to_dict_lists_items_with_anchors_and_scale(qid: str) -> None:
    d = QUESTIONNAIRES[qid].to_dict()
    assert d["id"] == qid and d["scale"] == [1, 2, 3, 4, 5]
    assert d["per_condition"] is PER_CONDITION[qid]
    assert [i["id"] for i in d["items"]] == ITEMS[qid]
    assert all(len(i["anchors"]) == 5 and i["text"] for i in d["items"])


def test_item_lookup() -> None:
    q = get_questionnaire("evaluation")
    assert q.item("q1_comfort").id == "q1_comfort"
    with pytest.raises(KeyError):
        q.item("q9")


@pytest.mark.parametrize("qid,condition", [
    ("demo_interface", None),
    *[("evaluation", c) for c in CONDITIONS],
    *[("real_robot", c) for c in CONDITIONS],
])
@pytest.mark.parametrize("score", [1, 3, 5])
def test_complete_answers_are_accepted(qid: str, condition: str | None, score: int) -> None:
    assert validate_answers(qid, complete(qid, score), condition) is QUESTIONNAIRES[qid]


def test_mixed_scores_in_any_order_are_accepted() -> None:
    answers = dict(zip(reversed(ITEMS["evaluation"]), (1, 5, 2), strict=True))
    validate_answers("evaluation", answers, "dwa")


BAD = [
    ("unknown questionnaire", "sus", {"q1": 3}, None, ["unknown questionnaire", "'sus'",
                                                        "demo_interface"]),
    ("missing item", "demo_interface",
     {"comfortable_interaction": 3, "intuitive_drawing": 3}, None,
     ["missing", "liked_environments"]),
    ("all missing", "evaluation", {}, "dwa", ["missing", "q1_comfort", "q3_preference"]),
    ("unknown item", "demo_interface", {**complete("demo_interface"), "fun": 4}, None,
     ["unknown item", "fun"]),
    ("item of another questionnaire", "evaluation",
     {**complete("evaluation"), "q4_like_simulation": 3}, "dwa",
     ["unknown item", "q4_like_simulation"]),
    ("score 0", "demo_interface", {**complete("demo_interface"), "intuitive_drawing": 0}, None,
     ["'intuitive_drawing'", "1-5", "got 0"]),
    ("score 6", "demo_interface", {**complete("demo_interface"), "liked_environments": 6},
     None, ["'liked_environments'", "1-5", "got 6"]),
    ("score -1", "evaluation", {**complete("evaluation"), "q1_comfort": -1}, "dwa",
     ["'q1_comfort'", "got -1"]),
    ("score '4'", "demo_interface", {**complete("demo_interface"), "liked_environments": "4"},
     None, ["'liked_environments'", "integer", "got '4'"]),
    ("score 4.0", "demo_interface", {**complete("demo_interface"), "liked_environments": 4.0},
     None, ["'liked_environments'", "got 4.0"]),
    ("score True", "demo_interface", {**complete("demo_interface"), "liked_environments": True},
     None, ["'liked_environments'", "got True"]),
    ("score None", "demo_interface", {**complete("demo_interface"), "liked_environments": None},
     None, ["'liked_environments'", "got None"]),
    ("evaluation without condition", "evaluation", complete("evaluation"), None,
     ["per condition", "own_policy", "got None"]),
    ("real_robot without condition", "real_robot", complete("real_robot"), None,
     ["per condition", "got None"]),
    ("unknown condition", "evaluation", complete("evaluation"), "teleop",
     ["condition", "'teleop'"]),
    ("condition on demo_interface", "demo_interface", complete("demo_interface"), "dwa",
     ["no conditions", "'dwa'"]),
]


@pytest.mark.parametrize("qid,answers,condition,words", [b[1:] for b in BAD],
                         ids=[b[0] for b in BAD])
def test_bad_answers_are_rejected_naming_the_problem(qid: str, answers: dict,
                                                     condition: str | None,
                                                     words: list[str]) -> None:
    with pytest.raises(AnswerError) as info:
        validate_answers(qid, answers, condition)
    for w in words:
        assert w in str(info.value), str(info.value)


def test_answer_error_is_a_value_error() -> None:
    assert issubclass(AnswerError, ValueError)
