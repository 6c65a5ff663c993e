"""Confidence intervals for result tables: a success rate is a binomial proportion, and
with tens to hundreds of episodes per setting its interval is what tells two rows apart."""

from __future__ import annotations

import math

import numpy as np

BOOTSTRAP_RESAMPLES = 2000


def wilson_interval(successes: float, trials: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% for z = 1.96): unlike the
    normal approximation it stays inside [0, 1] and is sound at 0 or all successes."""
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z / (1 + z * z / trials) * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials))
    return max(0.0, centre - half), min(1.0, centre + half)


def clustered_interval(values, clusters, z: float = 1.96) -> tuple[float, float]:
    """The mean of ``values`` and the half-width of its interval (95% for z = 1.96) where
    values of one cluster are not independent (G_D's samples of one video share its walk
    and goals): the cluster-robust standard error, from the squared sums of each cluster's
    deviations."""
    values = np.asarray(values, dtype=float)
    mean = float(values.mean())
    _, cluster = np.unique(clusters, return_inverse=True)
    sums = np.bincount(cluster, weights=values - mean)
    return mean, z * float(np.sqrt((sums**2).sum())) / len(values)


def sign_test(won: int, lost: int) -> float:
    """Two-sided exact sign test of paired outcomes: the chance of a split at least this
    uneven between ``won`` and ``lost`` episodes (those only one of two agents succeeds in)
    were each equally likely to go either way."""
    trials = won + lost
    if trials == 0:
        return 1.0
    tail = sum(math.comb(trials, k) for k in range(min(won, lost) + 1)) / 2.0**trials
    return min(1.0, 2.0 * tail)


def bootstrap_interval(
    values, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0, level: float = 0.95
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values`` (SPL per episode, which is
    no proportion). Seeded, so a table made twice from the same episodes is the same."""
    values = np.asarray(values, dtype=float)
    if len(values) == 0:
        return 0.0, 1.0
    draws = np.random.default_rng(seed).integers(0, len(values), size=(resamples, len(values)))
    means = values[draws].mean(axis=1)
    tail = (1.0 - level) / 2.0
    return float(np.quantile(means, tail)), float(np.quantile(means, 1.0 - tail))


def interval(metric: str, values) -> tuple[float, float]:
    """The 95% interval of a table cell: Wilson for a success rate (``*success``), the
    bootstrap for any other mean (SPL). It holds the cell's mean exactly: rounding alone puts
    Wilson's upper bound of 100 successes in 100 at 0.9999999999999999, and the bootstrap's
    of equal values a hair above them."""
    values = np.asarray(values, dtype=float)
    if metric.endswith("success"):
        low, high = wilson_interval(float(values.sum()), len(values))
    else:
        low, high = bootstrap_interval(values)
    if len(values) == 0:
        return low, high
    mean = float(values.mean())
    return min(low, mean), max(high, mean)
