"""The evaluation conditions (seed paper, "User Study"): one enum for the API, the DB and exports.

Each participant watches three robot controllers in the evaluation session, blinded: their own
learned policy, DWA and a social-cost planner. The values are the strings stored in the
database, sent over the API and written in exports.
"""

from __future__ import annotations

from enum import StrEnum


class Condition(StrEnum):
    """Which controller drives the robot in an evaluation episode."""

    OWN_POLICY = "own_policy"  # the participant's own TD3 + BC policy
    DWA = "dwa"  # the dynamic window approach
    SOCIAL_COST = "social_cost"  # a planner with a social cost around the person


CONDITIONS: tuple[str, ...] = tuple(c.value for c in Condition)  # in the paper's order


def parse_condition(value: str) -> Condition:
    """The condition named ``value``, or a ``ValueError`` listing the valid names."""
    try:
        return Condition(value)
    except ValueError:
        raise ValueError(f"unknown condition {value!r}; one of {', '.join(CONDITIONS)}") from None


def sql_check(column: str = "condition") -> str:
    """A SQL check-constraint expression that admits exactly the conditions (or NULL)."""
    names = ", ".join(f"'{c}'" for c in CONDITIONS)
    return f"{column} IS NULL OR {column} IN ({names})"


# -- the order of the conditions in the evaluation session ------------------------------------
class OrderDesign(StrEnum):
    """How a study orders the three conditions of each participant's evaluation session."""

    FIXED = "fixed"  # the seed paper's order for everyone: SC -> DWA -> Ours
    COUNTERBALANCED = "counterbalanced"  # every position and first-order carry-over balanced


ORDER_DESIGN_DEFAULT = OrderDesign.COUNTERBALANCED
PAPER_ORDER: tuple[Condition, ...] = (Condition.SOCIAL_COST, Condition.DWA, Condition.OWN_POLICY)

# The 6 orders of 3 conditions, in the sequence participants get them (enrolment rank mod 6).
# The first three are a Latin square (cyclic shifts of the paper's order) and the last three its
# mirror, so any 3 consecutive participants of a block already balance the positions, and a whole
# block of 6 balances them twice over and every ordered carry-over pair (X directly before Y)
# exactly twice: a Williams design for an odd number of conditions.
_S, _D, _O = PAPER_ORDER
COUNTERBALANCED_ORDERS: tuple[tuple[Condition, ...], ...] = (
    (_S, _D, _O), (_D, _O, _S), (_O, _S, _D),
    (_S, _O, _D), (_O, _D, _S), (_D, _S, _O))
BLOCK = len(COUNTERBALANCED_ORDERS)
LABELS: tuple[str, ...] = ("Robot A", "Robot B", "Robot C")  # what the participant sees


def parse_order_design(value: str) -> OrderDesign:
    """The design named ``value``, or a ``ValueError`` listing the valid names."""
    try:
        return OrderDesign(value)
    except ValueError:
        names = ", ".join(d.value for d in OrderDesign)
        raise ValueError(f"unknown condition order {value!r}; one of {names}") from None


def condition_order(design: str, rank: int) -> tuple[Condition, ...]:
    """The conditions, in the order the participant of enrolment ``rank`` (0 = the study's
    first) watches them under ``design``.

    Raises:
        ValueError: an unknown design or a negative rank.
    """
    design = parse_order_design(design)
    if isinstance(rank, bool) or not isinstance(rank, int) or rank < 0:
        raise ValueError(f"the enrolment rank must be an integer >= 0, got {rank!r}")
    if design is OrderDesign.FIXED:
        return PAPER_ORDER
    return COUNTERBALANCED_ORDERS[rank % BLOCK]


def position_counts(orders: list[tuple[str, ...]]) -> dict[str, list[int]]:
    """How often each condition holds each position (1st, 2nd, 3rd) over ``orders``."""
    out = {c: [0] * len(CONDITIONS) for c in CONDITIONS}
    for order in orders:
        for pos, c in enumerate(order):
            out[str(c)][pos] += 1
    return out


def carryover_counts(orders: list[tuple[str, ...]]) -> dict[tuple[str, str], int]:
    """How often condition X comes directly before Y over ``orders``, for every X != Y."""
    out = {(a, b): 0 for a in CONDITIONS for b in CONDITIONS if a != b}
    for order in orders:
        for a, b in zip(order, order[1:], strict=False):
            out[(str(a), str(b))] += 1
    return out
