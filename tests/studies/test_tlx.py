"""NASA-TLX definition, validation and scoring (pure, no database)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gelloforce.studies.errors import TLXValidationError
from gelloforce.studies.tlx import (
    PAIRS,
    SUBSCALE_KEYS,
    SUBSCALES_BY_KEY,
    raw_tlx,
    validate_pairwise,
    validate_ratings,
    weighted_tlx,
    weights_from_pairwise,
)

VALID = {
    "mental": 55,
    "physical": 40,
    "temporal": 30,
    "performance": 20,
    "effort": 50,
    "frustration": 25,
}


def test_official_wording_and_anchors():
    assert SUBSCALE_KEYS == (
        "mental",
        "physical",
        "temporal",
        "performance",
        "effort",
        "frustration",
    )
    assert SUBSCALES_BY_KEY["mental"].question == "How mentally demanding was the task?"
    assert (
        SUBSCALES_BY_KEY["temporal"].question == "How hurried or rushed was the pace of the task?"
    )
    assert SUBSCALES_BY_KEY["frustration"].question == (
        "How insecure, discouraged, irritated, stressed, and annoyed were you?"
    )
    perf = SUBSCALES_BY_KEY["performance"]
    # Performance runs from good (0) to poor (100), unlike the other five.
    assert (perf.low_anchor, perf.high_anchor) == ("Perfect", "Failure")
    assert {
        (s.low_anchor, s.high_anchor) for k, s in SUBSCALES_BY_KEY.items() if k != "performance"
    } == {("Very Low", "Very High")}


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (37, "37 is not a multiple of 5"),
        (-5, "-5 is outside 0-100"),
        (105, "105 is outside 0-100"),
        (True, "is not a number"),
        (52.5, "not a whole number"),
        ("50", "is not a number"),
    ],
)
def test_bad_value_names_subscale_and_rule(value, message):
    with pytest.raises(TLXValidationError, match=message) as info:
        validate_ratings({**VALID, "effort": value})
    assert "effort (Effort)" in str(info.value)


def test_missing_and_unknown_subscales_are_named():
    partial = {k: v for k, v in VALID.items() if k != "frustration"}
    with pytest.raises(TLXValidationError, match="missing subscale.*frustration"):
        validate_ratings(partial)
    with pytest.raises(TLXValidationError, match="unknown subscale.*'fun'"):
        validate_ratings({**VALID, "fun": 10})


def test_whole_floats_are_accepted_as_ints():
    assert validate_ratings({**VALID, "mental": 55.0})["mental"] == 55


ratings_strategy = st.fixed_dictionaries(
    {k: st.integers(0, 20).map(lambda i: 5 * i) for k in SUBSCALE_KEYS}
)


@given(ratings_strategy)
def test_raw_score_is_mean_and_in_range(ratings):
    score = raw_tlx(validate_ratings(ratings))
    assert min(ratings.values()) <= score <= max(ratings.values())
    assert score * 6 == sum(ratings.values())


@given(ratings_strategy, st.lists(st.booleans(), min_size=15, max_size=15))
def test_weights_sum_to_15_and_weighted_score_in_range(ratings, picks):
    choices = {pair: pair[0] if pick else pair[1] for pair, pick in zip(PAIRS, picks, strict=True)}
    weights = weights_from_pairwise(validate_pairwise(choices))
    assert sum(weights.values()) == 15
    assert all(0 <= w <= 5 for w in weights.values())
    score = weighted_tlx(ratings, weights)
    assert min(ratings.values()) <= score <= max(ratings.values())


def test_equal_ratings_give_that_weighted_score():
    choices = {pair: pair[1] for pair in PAIRS}
    assert weighted_tlx(dict.fromkeys(SUBSCALE_KEYS, 35), weights_from_pairwise(choices)) == 35


def test_weighted_score_by_hand():
    # mental wins all 5 of its pairs, physical 4, ... frustration 0: weights 5,4,3,2,1,0.
    choices = {pair: pair[0] for pair in PAIRS}
    weights = weights_from_pairwise(choices)
    assert list(weights.values()) == [5, 4, 3, 2, 1, 0]
    ratings = dict(zip(SUBSCALE_KEYS, [100, 50, 0, 0, 0, 100], strict=True))
    assert weighted_tlx(ratings, weights) == pytest.approx((500 + 200) / 15)


def test_pairwise_refusals():
    choices = {pair: pair[0] for pair in PAIRS}
    with pytest.raises(TLXValidationError, match="14 of 15|1 of 15 comparisons missing"):
        validate_pairwise(dict(list(choices.items())[1:]))
    with pytest.raises(TLXValidationError, match="not one of the pair"):
        validate_pairwise({**choices, ("mental", "physical"): "effort"})
    reversed_dup = {**choices, ("physical", "mental"): "mental"}
    with pytest.raises(TLXValidationError, match="given twice"):
        validate_pairwise(reversed_dup)
    # Either order of a pair is accepted.
    flipped = {(b, a): w for (a, b), w in choices.items()}
    assert validate_pairwise(flipped) == choices
