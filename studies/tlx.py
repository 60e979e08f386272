"""NASA Task Load Index: the six subscales as data, validation of answers, raw and weighted scores.

The wording and anchors are those of the NASA TLX paper-and-pencil form (Hart &
Staveland 1988; NASA Ames, "NASA Task Load Index (TLX) v1.0"). They live here as data so
the web form renders exactly the same text the analysis refers to.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass

from gelloforce.studies.errors import TLXValidationError

RATING_MIN = 0
RATING_MAX = 100
RATING_STEP = 5


@dataclass(frozen=True)
class Subscale:
    """One TLX subscale as the participant sees it."""

    key: str
    """Column and CSV name, e.g. ``"mental"``."""
    title: str
    """Heading on the form, e.g. ``"Mental Demand"``."""
    question: str
    """The official question."""
    low_anchor: str
    """Label at 0 (left end of the scale)."""
    high_anchor: str
    """Label at 100 (right end of the scale)."""


#: The six subscales in the order of the official form. Performance runs from good
#: ("Perfect", 0) to poor ("Failure", 100), so on every subscale a higher number means
#: more workload and the raw score is a plain mean.
SUBSCALES: tuple[Subscale, ...] = (
    Subscale(
        "mental", "Mental Demand", "How mentally demanding was the task?", "Very Low", "Very High"
    ),
    Subscale(
        "physical",
        "Physical Demand",
        "How physically demanding was the task?",
        "Very Low",
        "Very High",
    ),
    Subscale(
        "temporal",
        "Temporal Demand",
        "How hurried or rushed was the pace of the task?",
        "Very Low",
        "Very High",
    ),
    Subscale(
        "performance",
        "Performance",
        "How successful were you in accomplishing what you were asked to do?",
        "Perfect",
        "Failure",
    ),
    Subscale(
        "effort",
        "Effort",
        "How hard did you have to work to accomplish your level of performance?",
        "Very Low",
        "Very High",
    ),
    Subscale(
        "frustration",
        "Frustration",
        "How insecure, discouraged, irritated, stressed, and annoyed were you?",
        "Very Low",
        "Very High",
    ),
)

SUBSCALE_KEYS: tuple[str, ...] = tuple(s.key for s in SUBSCALES)
SUBSCALES_BY_KEY: dict[str, Subscale] = {s.key: s for s in SUBSCALES}

#: The 15 pairwise comparisons of the weighting procedure, in a fixed canonical order
#: (each unordered pair once, keys in form order).
PAIRS: tuple[tuple[str, str], ...] = tuple(itertools.combinations(SUBSCALE_KEYS, 2))


def validate_ratings(ratings: Mapping[str, object]) -> dict[str, int]:
    """Check one set of six ratings and return it as plain ints in form order.

    Rules: exactly the six subscale keys, each an integer from 0 to 100 in steps of 5.
    Booleans and non-integral numbers are refused rather than coerced, because a silently
    rounded rating is a wrong data point.

    Raises:
        TLXValidationError: naming the subscale and the rule it breaks.
    """
    if not isinstance(ratings, Mapping):
        raise TLXValidationError("ratings must be a mapping of subscale name to value")
    unknown = sorted(set(ratings) - set(SUBSCALE_KEYS))
    if unknown:
        raise TLXValidationError(
            f"unknown subscale(s) {', '.join(map(repr, unknown))}; expected {', '.join(SUBSCALE_KEYS)}"
        )
    missing = [k for k in SUBSCALE_KEYS if k not in ratings or ratings[k] is None]
    if missing:
        raise TLXValidationError(
            f"missing subscale(s): {', '.join(missing)} (all six TLX subscales must be rated)"
        )
    clean: dict[str, int] = {}
    for key in SUBSCALE_KEYS:
        clean[key] = _validate_value(key, ratings[key])
    return clean


def _validate_value(key: str, value: object) -> int:
    title = SUBSCALES_BY_KEY[key].title
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TLXValidationError(f"{key} ({title}): {value!r} is not a number")
    if isinstance(value, float) and not value.is_integer():
        raise TLXValidationError(f"{key} ({title}): {value!r} is not a whole number")
    number = int(value)
    if not RATING_MIN <= number <= RATING_MAX:
        raise TLXValidationError(f"{key} ({title}): {number} is outside {RATING_MIN}-{RATING_MAX}")
    if number % RATING_STEP:
        raise TLXValidationError(
            f"{key} ({title}): {number} is not a multiple of {RATING_STEP} "
            f"(ratings go {RATING_MIN}-{RATING_MAX} in steps of {RATING_STEP})"
        )
    return number


def raw_tlx(ratings: Mapping[str, int]) -> float:
    """Raw TLX ("RTLX"): the unweighted mean of the six subscale ratings, 0-100."""
    return sum(ratings[k] for k in SUBSCALE_KEYS) / len(SUBSCALE_KEYS)


def normalize_pair(a: str, b: str) -> tuple[str, str]:
    """Return the pair in canonical (form) order, so ("effort", "mental") == ("mental", "effort")."""
    ia, ib = SUBSCALE_KEYS.index(a), SUBSCALE_KEYS.index(b)
    return (a, b) if ia < ib else (b, a)


def validate_pairwise(choices: Mapping[tuple[str, str], str]) -> dict[tuple[str, str], str]:
    """Check the 15 pairwise choices: every pair exactly once, the winner one of the pair.

    Args:
        choices: maps a pair of subscale keys (either order) to the key the participant
            judged the more important contributor to workload.

    Returns:
        The choices keyed by canonical pair, in :data:`PAIRS` order.

    Raises:
        TLXValidationError: on an unknown subscale, a pair given twice, a missing pair or
            a winner that is not in its pair.
    """
    clean: dict[tuple[str, str], str] = {}
    for pair, winner in choices.items():
        if not (isinstance(pair, tuple) and len(pair) == 2) or pair[0] == pair[1]:
            raise TLXValidationError(f"pairwise: {pair!r} is not a pair of two different subscales")
        for key in pair:
            if key not in SUBSCALES_BY_KEY:
                raise TLXValidationError(f"pairwise: unknown subscale {key!r} in pair {pair!r}")
        canon = normalize_pair(*pair)
        if canon in clean:
            raise TLXValidationError(f"pairwise: pair {canon[0]}/{canon[1]} given twice")
        if winner not in canon:
            raise TLXValidationError(
                f"pairwise: choice {winner!r} for pair {canon[0]}/{canon[1]} is not one of the pair"
            )
        clean[canon] = winner
    missing = [f"{a}/{b}" for a, b in PAIRS if (a, b) not in clean]
    if missing:
        raise TLXValidationError(
            f"pairwise: {len(missing)} of 15 comparisons missing ({', '.join(missing)})"
        )
    return {pair: clean[pair] for pair in PAIRS}


def weights_from_pairwise(choices: Mapping[tuple[str, str], str]) -> dict[str, int]:
    """Tally how often each subscale was chosen: weights 0-5 that sum to 15."""
    weights = dict.fromkeys(SUBSCALE_KEYS, 0)
    for winner in choices.values():
        weights[winner] += 1
    return weights


def weighted_tlx(ratings: Mapping[str, int], weights: Mapping[str, int]) -> float:
    """Weighted TLX: sum(weight_i * rating_i) / 15, the overall workload of Hart & Staveland."""
    total = sum(weights[k] for k in SUBSCALE_KEYS)
    if total != len(PAIRS):
        raise TLXValidationError(f"pairwise weights sum to {total}, expected {len(PAIRS)}")
    return sum(weights[k] * ratings[k] for k in SUBSCALE_KEYS) / total
