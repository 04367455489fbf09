"""The report's statistics: the interquartile mean with its stratified bootstrap
interval (Agarwal et al. 2021) and the one Wilson interval of a rate."""

from __future__ import annotations

import math
import warnings

import numpy as np

CONFIDENCE = 0.95
N_RESAMPLES = 10_000


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50 % (rliable's ``aggregate_iqm``)."""
    from scipy.stats import trim_mean

    return trim_mean(x, proportiontocut=0.25, axis=axis)


def iqm_ci(strata: list[np.ndarray]) -> tuple[float, float, float]:
    """IQM of the pooled scores and its 95 % stratified percentile-bootstrap CI.

    Each stratum (a task; here, usually a cell's seeds) is resampled with replacement on
    its own, as rliable does; a stratum of fewer than 2 scores gives no interval (NaN).
    """
    from scipy.stats import bootstrap

    point = float(iqm(np.concatenate(strata)))
    if min(len(s) for s in strata) < 2:
        return point, math.nan, math.nan

    def statistic(*samples, axis=-1):
        return iqm(np.concatenate(samples, axis=axis), axis=axis)

    with warnings.catch_warnings():  # equal scores: a degenerate (zero-width) interval
        warnings.simplefilter("ignore")
        res = bootstrap(
            tuple(np.asarray(s, float) for s in strata),
            statistic,
            n_resamples=N_RESAMPLES,
            confidence_level=CONFIDENCE,
            method="percentile",
            vectorized=True,
            rng=np.random.default_rng(0),
        )
    return point, float(res.confidence_interval.low), float(res.confidence_interval.high)


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of ``k`` successes in ``n`` trials, in % (Wilson 1927;
    ``z`` = 1.96 for 95 %): the interval of a crash rate that stays inside [0, 100] and
    is not zero-width at 0 crashes."""
    if n <= 0:
        raise ValueError(f"wilson: n must be positive, got {n}")
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return 100 * max(0.0, centre - half), 100 * min(1.0, centre + half)
