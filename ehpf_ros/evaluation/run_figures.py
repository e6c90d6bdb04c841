"""
The figures of one run's results: ratios to the shortest path, backslides, the explore budget.

A *backslide* is an attempt k > 1 that fails after an earlier attempt reached the goal, or that
drives more than BACKSLIDE_TOLERANCE x the shortest earlier attempt that reached it. In explore
mode an attempt longer than (1 + explore budget) x that best earlier attempt is *over budget*;
the budget is the navigator's ``EXPLORE_BUDGET`` where it has one, else DEFAULT_EXPLORE_BUDGET.
The suite bench and the campaign judge runs with these same functions.
"""

import math

from ehpf_ros.planning import navigator

BACKSLIDE_TOLERANCE = 1.05  # a later attempt may drive this much over the best earlier one
DEFAULT_EXPLORE_BUDGET = 0.25  # explore's allowance over the best earlier attempt, if unnamed


def ratio(length, shortest):
    """Return length / shortest, NaN when either is unknown."""
    if length is None or not shortest:
        return math.nan
    return length / shortest


def mean(values):
    """Return the mean of the finite values, NaN when there are none."""
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite) / len(finite) if finite else math.nan


def worst(values):
    """Return the largest of the finite values, NaN when there are none."""
    finite = [v for v in values if math.isfinite(v)]
    return max(finite) if finite else math.nan


def explore_budget() -> tuple[float, str]:
    """Return the explore budget and where it came from."""
    budget = getattr(navigator, 'EXPLORE_BUDGET', None)
    if budget is None:
        return DEFAULT_EXPLORE_BUDGET, 'the bench default: the navigator has no EXPLORE_BUDGET'
    return float(budget), 'navigator.EXPLORE_BUDGET'


def judge_attempts(reached: list[bool], lengths: list[float], budget: float | None):
    """
    Return per attempt whether it backslid and whether it went over the explore budget.

    ``lengths`` are driven lengths [m] (any value where not reached); ``budget`` is None
    outside explore mode. Attempt 1 has nothing before it and is never flagged.
    """
    backslid, over_budget = [False], [False]
    for k in range(1, len(reached)):
        earlier = [lengths[j] for j in range(k) if reached[j]]
        best = min(earlier) if earlier else None
        backslid.append(best is not None
                        and (not reached[k] or lengths[k] > BACKSLIDE_TOLERANCE * best))
        over_budget.append(best is not None and budget is not None and reached[k]
                           and lengths[k] > (1.0 + budget) * best)
    return backslid, over_budget


def summarise(results: dict, attempts: int, mode: str, budget: float) -> dict:
    """Return the figures of one run's results.json data (see recording.assemble_results)."""
    shortest = results.get('shortest_path_m')
    by_number = {a['attempt']: a for a in results.get('attempts', [])}
    reached = [bool(by_number.get(k, {}).get('reached_goal')) for k in range(1, attempts + 1)]
    lengths = [by_number.get(k, {}).get('path_length_m', math.nan) for k in range(1, attempts + 1)]
    backslid, over_budget = judge_attempts(reached, lengths,
                                           budget if mode == 'explore' else None)
    row = {'shortest_m': shortest,
           'ratio_hpf': ratio(results.get('global_hpf', {}).get('path_length_m'), shortest),
           'collisions': sum(a['collisions'] for a in results.get('attempts', []))}
    for k in range(attempts):
        row[f'reached{k + 1}'] = reached[k]
        row[f'length{k + 1}'] = lengths[k] if reached[k] else math.nan
        row[f'ratio{k + 1}'] = ratio(lengths[k], shortest) if reached[k] else math.nan
        row[f'backslide{k + 1}'] = backslid[k]
        row[f'over_budget{k + 1}'] = over_budget[k]
    row['backslide'] = any(backslid)
    row['over_budget'] = sum(over_budget)
    return row
