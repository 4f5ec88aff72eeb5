"""The expected cost of trying subgoals in order (Learning over Subgoals Planning).

Stein, Bradley and Roy ("Learning over Subgoals for Efficient Navigation of
Structured, Unknown Environments", CoRL 2018) give each frontier subgoal ``s`` three
properties: ``p_s``, the probability that the unknown space beyond it leads to the
goal; ``R_s``, the expected cost from it to the goal if it does; ``E_s``, the expected
cost of exploring beyond it and coming back if it does not. A robot that tries
subgoals in the order ``s_1, s_2, ...`` pays, in expectation,

    D(robot, s_1) + p_1 R_1 + (1 - p_1) [E_1 + D(s_1, s_2) + p_2 R_2 + (1 - p_2) [E_2 + ...]]

(every subgoal failing costs nothing more: the ordering ends). The subgoal to head
for is the first of the cheapest ordering. :func:`first_subgoal_costs` gives, for each
subgoal, the least expected cost of an ordering that begins with it -- exactly, by
dynamic programming over the subsets of subgoals still to try (``2^n n^2`` steps; the
view offers at most ``candidates.max_candidates``, 8 by default).
"""

from __future__ import annotations

import numpy as np

#: More subgoals than this are ordered among the cheapest this many (the rest are tried
#: first or not at all): 2^12 subsets is the most the exact search is given.
MAX_EXACT = 12


def ordering_cost(order, p, success_m, explore_m, robot_m, between_m) -> float:
    """The expected cost of trying the subgoals in ``order`` (the formula above).

    >>> ordering_cost([0, 1], [0.5, 1.0], [10.0, 20.0], [4.0, 0.0], [2.0, 3.0], [[0.0, 5.0], [5.0, 0.0]])
    21.5
    """
    p, success_m, explore_m = (np.asarray(a, float) for a in (p, success_m, explore_m))
    robot_m, between_m = np.asarray(robot_m, float), np.asarray(between_m, float)
    cost, still, last = 0.0, 1.0, None
    for s in order:
        travel = robot_m[s] if last is None else between_m[last, s]
        cost += still * (travel + p[s] * success_m[s] + (1 - p[s]) * explore_m[s])
        still *= 1 - p[s]
        last = s
    return float(cost)


def first_subgoal_costs(p, success_m, explore_m, robot_m, between_m) -> np.ndarray:
    """For each subgoal, the least expected cost of an ordering of all of them that
    begins with it.

    Parameters
    ----------
    p : array (n,)
        Probability that the unknown space beyond each subgoal leads to the goal.
    success_m, explore_m : arrays (n,)
        Expected cost on to the goal if it does; of exploring and coming back if not.
    robot_m : array (n,)
        Known distance from the robot to each subgoal.
    between_m : array (n, n)
        Known distances between the subgoals.

    Examples
    --------
    A near room (5 m, 10 % likely the way, 6 m to look in and come back) and a far
    corridor (12 m, surely the way, 20 m on). Trying the room first costs
    5 + 0.1 * 15 + 0.9 * (6 + 9 + 20) = 38; going straight to the corridor 32.

    >>> first_subgoal_costs([0.1, 1.0], [15.0, 20.0], [6.0, 0.0], [5.0, 12.0],
    ...                     [[0.0, 9.0], [9.0, 0.0]]).round(2).tolist()
    [38.0, 32.0]
    """
    p = np.clip(np.asarray(p, float), 0.0, 1.0)
    success_m, explore_m = np.asarray(success_m, float), np.asarray(explore_m, float)
    robot_m, between_m = np.asarray(robot_m, float), np.asarray(between_m, float)
    n = len(p)
    if n == 0:
        return np.zeros(0)
    # the part of a step that does not depend on what comes after it
    own = p * success_m + (1 - p) * explore_m
    if n > MAX_EXACT:
        # order the rest among the cheapest MAX_EXACT - 1 by their own cost, exactly
        out = np.empty(n)
        alone = robot_m + own
        for s in range(n):
            others = [i for i in np.argsort(alone, kind="stable") if i != s][: MAX_EXACT - 1]
            keep = np.array([s, *others])
            out[s] = first_subgoal_costs(
                p[keep], success_m[keep], explore_m[keep], robot_m[keep], between_m[np.ix_(keep, keep)]
            )[0]
        return out
    full = (1 << n) - 1
    bits = 1 << np.arange(n)
    # after[mask, l]: least expected cost to go once the subgoals in mask have been tried
    # and failed, the robot standing at l (in mask); every subgoal tried: nothing more
    after = np.full((1 << n, n), np.inf)
    after[full] = 0.0
    step = between_m + own[None, :]  # step[l, m]: from l on to m, before m's own failure
    masks = np.arange(1 << n)
    popcount = np.array([bin(m).count("1") for m in range(1 << n)])
    for k in range(n - 1, 0, -1):
        level = masks[popcount == k]
        untried = (level[:, None] & bits[None, :]) == 0  # (K, m)
        nxt = after[level[:, None] | bits[None, :], np.arange(n)[None, :]]  # (K, m)
        with np.errstate(invalid="ignore"):  # 0 * inf where a subgoal is sure: not taken
            nxt = np.where(untried, (1 - p)[None, :] * nxt, np.inf)
        best = (step[None, :, :] + nxt[:, None, :]).min(axis=2)  # (K, l)
        at = ~untried  # the robot stands at a subgoal already tried
        after[level] = np.where(at, best, np.inf)
    return robot_m + own + (1 - p) * after[bits, np.arange(n)]
