"""The evaluation session's order designs: the paper's fixed order and the counterbalanced one,
and the plan of steps a session walks through."""

from __future__ import annotations

import itertools

import pytest

from study.conditions import (
    BLOCK,
    COUNTERBALANCED_ORDERS,
    LABELS,
    PAPER_ORDER,
    carryover_counts,
    condition_order,
    position_counts,
)
from study.protocol import EvaluationPlan, ProtocolError


def test_fixed_gives_the_papers_order_to_everyone() -> None:
    assert [str(c) for c in PAPER_ORDER] == ["social_cost", "dwa", "own_policy"]
    assert {condition_order("fixed", k) for k in range(13)} == {PAPER_ORDER}


def test_counterbalanced_block_of_six_balances_positions_and_carryover() -> None:
    assert BLOCK == 6 and len(LABELS) == 3
    assert sorted(COUNTERBALANCED_ORDERS) == sorted(itertools.permutations(PAPER_ORDER))
    for start in (0, 6, 12):  # every block, not only the first
        orders = [condition_order("counterbalanced", k) for k in range(start, start + 6)]
        assert len(set(orders)) == 6
        assert all(c == [2, 2, 2] for c in position_counts(orders).values())
        assert set(carryover_counts(orders).values()) == {2}  # all 6 ordered pairs twice
    half = [condition_order("counterbalanced", k) for k in range(3)]  # a Latin square already
    assert all(c == [1, 1, 1] for c in position_counts(half).values())


def test_bad_design_or_rank_names_what_is_wrong() -> None:
    with pytest.raises(ValueError, match="unknown condition order 'random'; one of fixed, "
                                         "counterbalanced"):
        condition_order("random", 0)
    with pytest.raises(ValueError, match="rank must be an integer >= 0, got -1"):
        condition_order("counterbalanced", -1)


def test_the_plan_walks_conditions_layouts_scenarios_then_surveys() -> None:
    plan = EvaluationPlan(PAPER_ORDER)
    assert len(plan.episodes) == 24 and plan.episodes_per_condition() == 8
    kinds = [s.kind for s in plan.steps]
    assert kinds == (["episode"] * 8 + ["survey"]) * 3 + ["final"]
    first = plan.steps[:9]
    assert {s.condition for s in first} == {"social_cost"} and {s.position for s in first} == {1}
    assert [(s.layout, s.scenario) for s in first[:8]] == [
        (lay, k) for lay in ("corridor", "room") for k in range(4)]
    assert plan.steps[-2].condition == "own_policy" and plan.steps[-2].position == 3
    with pytest.raises(ProtocolError, match="names each condition once"):
        EvaluationPlan(("dwa", "dwa"))
