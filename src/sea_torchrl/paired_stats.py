"""Paired bootstrap statistics for comparing methods on the same episodes: resampling houses (and training
seeds), percentile intervals, bootstrap p-values and Holm's adjustment.

Pure numpy functions, used by ``python -m sea_torchrl.compare`` (:mod:`sea_torchrl.compare`) and usable on
anyone's per-episode differences. A comparison is ``diff`` (S, E): for each of S training seeds of a method
and each of E episodes, the method's final value minus the baseline's on the same episode; ``house`` (E,)
says which house each episode is in. Houses are the unit of resampling (episodes of one house are not
independent draws of the world), and seeds are resampled too when there are several (a hierarchical,
two-level bootstrap). The whole procedure, with its reasons, is in ``docs/compare.md``.

Examples:
    >>> import numpy as np
    >>> diff = np.array([[1.0, 2.0, 6.0]])                      # one seed, three episodes in three houses
    >>> houses, seeds = resample_counts(3, 1, resamples=5, seed=0)
    >>> houses.sum(1).tolist(), seeds.tolist()                  # each resample: 3 houses drawn, the seed kept
    ([3, 3, 3, 3, 3], [[1], [1], [1], [1], [1]])
    >>> replicates = bootstrap_means(diff, np.array([0, 1, 2]), houses, seeds)
    >>> bool(replicates.min() >= 1.0 and replicates.max() <= 6.0)
    True
    >>> holm([0.01, 0.04, 0.03])
    [0.03, 0.06, 0.06]
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: Added to a count before rounding it down, so that a level whose count is a whole number in exact
#: arithmetic (0.025 * 10000) is not rounded to the integer below by a last-bit error.
_COUNT_SLACK = 1e-9


def resample_counts(houses: int, seeds: int, *, resamples: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """How often each house and each seed is drawn in each bootstrap resample.

    Resample ``b`` draws ``houses`` houses with replacement, uniformly, and ``seeds`` seeds likewise,
    independently of the houses: multinomial counts, the same as counting ``rng.integers`` draws. Seeds are
    crossed with houses (a seed's policy meets every house), so the seeds drawn apply to every house drawn.

    Args:
        houses: H >= 1.
        seeds: S >= 1 (1: the seed is always kept, a plain paired bootstrap over houses).
        resamples: B >= 1.
        seed: of the ``numpy.random.default_rng`` that draws them (the house counts first, then the seeds').

    Returns:
        house counts (B, H) int64 and seed counts (B, S) int64; each row sums to H, resp. S.
    """
    if houses < 1 or seeds < 1 or resamples < 1:
        raise ValueError(f"houses, seeds and resamples must be >= 1; got {houses}, {seeds}, {resamples}")
    rng = np.random.default_rng(seed)
    house_counts = rng.multinomial(houses, np.full(houses, 1.0 / houses), size=resamples)
    seed_counts = rng.multinomial(seeds, np.full(seeds, 1.0 / seeds), size=resamples)
    return house_counts.astype(np.int64), seed_counts.astype(np.int64)


def bootstrap_means(
    diff: np.ndarray, house: np.ndarray, house_counts: np.ndarray, seed_counts: np.ndarray
) -> np.ndarray:
    """The mean paired difference of each resample: every episode of a drawn house, under every drawn seed.

    Resample ``b``'s value is ``sum_{s, e} k[b, s] c[b, house[e]] diff[s, e] / sum_{s, e} k[b, s] c[b,
    house[e]]``: the mean over the episodes of the drawn houses (a house drawn twice counts twice) and the
    drawn seeds. With all counts 1 it is ``diff.mean()``.

    Args:
        diff: (S, E) float, method minus baseline per seed and episode.
        house: (E,) int64 in ``[0, H)``, the house of each episode.
        house_counts: (B, H) counts (:func:`resample_counts`, or every resample enumerated).
        seed_counts: (B, S) counts.

    Returns:
        (B,) float64.

    Examples:
        >>> diff = np.array([[1.0, 3.0, 8.0]])                    # episodes 0 and 1 in house 0, 2 in house 1
        >>> bootstrap_means(diff, np.array([0, 0, 1]), np.array([[1, 1], [2, 0], [0, 2]]), np.ones((3, 1)))
        array([4., 2., 8.])
    """
    diff = np.asarray(diff, dtype=np.float64)
    house = np.asarray(house, dtype=np.int64)
    n_houses = house_counts.shape[1]
    if diff.ndim != 2 or house.shape != (diff.shape[1],) or seed_counts.shape[1] != diff.shape[0]:
        raise ValueError(
            f"diff must be (S, E) with house (E,) and seed_counts (B, S); got {diff.shape}, "
            f"{house.shape}, {seed_counts.shape}"
        )
    if house.size and (house.min() < 0 or house.max() >= n_houses):
        raise ValueError(f"house must lie in [0, {n_houses}); got values {house.min()}..{house.max()}")
    sums = np.stack([np.bincount(house, weights=row, minlength=n_houses) for row in diff])  # (S, H)
    episodes = np.bincount(house, minlength=n_houses).astype(np.float64)  # (H,)
    total = np.einsum("bs,sh,bh->b", seed_counts.astype(np.float64), sums, house_counts.astype(np.float64))
    count = seed_counts.sum(1) * (house_counts.astype(np.float64) @ episodes)
    return total / count


def bootstrap_p(replicates: np.ndarray) -> float:
    """Two-sided bootstrap p-value of "the mean difference is 0": ``min(1, 2 (1 + L) / (B + 1))``, with L the
    smaller of the counts of replicates ``<= 0`` and ``>= 0``.

    The ``+ 1`` counts the observed data as one of the resamples, so p is never 0 and at least
    ``2 / (B + 1)``. Replicates all exactly 0 (a run against itself) give 1.

    Examples:
        >>> bootstrap_p(np.array([0.5, 1.0, 2.0, 3.0]))    # none <= 0: 2 * 1 / 5
        0.4
        >>> bootstrap_p(np.zeros(9))
        1.0
    """
    below, above = int((replicates <= 0).sum()), int((replicates >= 0).sum())
    return min(1.0, 2.0 * (1 + min(below, above)) / (len(replicates) + 1))


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's (1979) step-down adjusted p-values, in the order given.

    With the m p-values sorted, ``p_(1) <= ... <= p_(m)``, the adjusted
    ``p~_(j) = min(1, max_{i <= j} (m - i + 1) p_(i))``; rejecting the hypotheses with ``p~ <= alpha`` keeps
    the family-wise error rate at ``alpha``. Ties keep their given order.

    Examples:
        >>> holm([0.01, 0.04, 0.03])        # 3 * 0.01; max(0.03, 2 * 0.03); max(0.06, 1 * 0.04)
        [0.03, 0.06, 0.06]
        >>> holm([0.5, 0.2])
        [0.5, 0.4]
    """
    m = len(p_values)
    adjusted = [0.0] * m
    running = 0.0
    for rank, i in enumerate(sorted(range(m), key=lambda i: p_values[i])):
        running = max(running, (m - rank) * p_values[i])
        adjusted[i] = min(1.0, running)
    return adjusted


def tail_count(alpha: float, resamples: int) -> int:
    """``k = floor(alpha (B + 1) / 2)``: how many replicates each tail of a ``1 - alpha`` interval leaves out
    (plus one), the order statistics of :func:`percentile_interval`.

    Raises:
        ValueError: ``k < 1``: too few resamples for the level (B must be at least ``2 / alpha - 1``).

    Examples:
        >>> tail_count(0.05, 10_000), tail_count(0.05 / 6, 10_000)
        (250, 41)
    """
    k = math.floor(alpha * (resamples + 1) / 2 + _COUNT_SLACK)
    if k < 1:
        raise ValueError(
            f"{resamples} resamples are too few for a {1 - alpha:.4%} interval: use at least "
            f"{math.ceil(2 / alpha - 1)}"
        )
    return k


def percentile_interval(replicates: np.ndarray, alpha: float) -> tuple[float, float]:
    """The ``1 - alpha`` percentile interval: order statistics ``k`` and ``B + 1 - k`` of the replicates,
    ``k =`` :func:`tail_count`.

    Its lower end is > 0 exactly when fewer than ``k`` replicates are ``<= 0``, i.e. when
    :func:`bootstrap_p` ``<= alpha`` with most replicates above 0 (and the upper end < 0 likewise): the
    interval and the p-value always agree.

    Examples:
        >>> percentile_interval(np.arange(1.0, 40.0), 0.1)     # B = 39: k = 2, the 2nd and the 38th
        (2.0, 38.0)
    """
    k = tail_count(alpha, len(replicates))
    ordered = np.sort(replicates)
    return float(ordered[k - 1]), float(ordered[len(ordered) - k])
