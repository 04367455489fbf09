"""The report's statistics: the interquartile mean with its stratified bootstrap
interval and the probability of improvement with its own, as rliable defines them
(Agarwal et al. 2021, written here against its published definitions: the package pulls
in pandas, statsmodels, arch and seaborn), a learning curve's IQM band, the bootstrap
interval of a mean over seeds and of a difference of IQMs, and the one Wilson interval of
a rate."""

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


def iqm_difference_ci(
    x: np.ndarray, y: np.ndarray, n_resamples: int = N_RESAMPLES, seed: int = 0
) -> tuple[float, float, float]:
    """IQM(``x``) − IQM(``y``) and its 95 % percentile-bootstrap CI, the runs of ``x``
    and those of ``y`` resampled with replacement, independently (two sets of seeds, not
    pairs): e.g. a design's final returns against its own base's. Fewer than 2 runs on
    either side give no interval (NaN)."""
    return _difference_ci(x, y, iqm, n_resamples, seed)


def mean_difference_ci(
    x: np.ndarray, y: np.ndarray, n_resamples: int = N_RESAMPLES, seed: int = 0
) -> tuple[float, float, float]:
    """mean(``x``) − mean(``y``) and its 95 % percentile-bootstrap CI, resampled as
    :func:`iqm_difference_ci`: e.g. a driving design's crash % over its seeds against its
    base's, the seed being the unit drawn."""
    return _difference_ci(x, y, np.mean, n_resamples, seed)


def _difference_ci(x, y, statistic, n_resamples: int, seed: int) -> tuple[float, float, float]:
    x, y = np.asarray(x, float), np.asarray(y, float)
    point = float(statistic(x) - statistic(y))
    if min(len(x), len(y)) < 2:
        return point, math.nan, math.nan
    rng = np.random.default_rng(seed)
    rx = x[rng.integers(0, len(x), size=(n_resamples, len(x)))]
    ry = y[rng.integers(0, len(y), size=(n_resamples, len(y)))]
    lo, hi = _percentiles(statistic(rx, axis=1) - statistic(ry, axis=1))
    return point, float(lo), float(hi)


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


N_BAND_RESAMPLES = 2_000  # per evaluation step of a learning curve's band


def _percentiles(stats: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    tail = 100 * (1 - CONFIDENCE) / 2
    lo, hi = np.percentile(stats, [tail, 100 - tail], axis=axis)
    return lo, hi


def iqm_band(
    returns: np.ndarray, n_resamples: int = N_BAND_RESAMPLES, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A learning curve's IQM over seeds at each evaluation and its 95 % percentile
    bootstrap band: ``returns`` is (seeds, evaluations); the seeds are resampled with
    replacement, the same resample at every evaluation (a seed's curve stays whole).
    With fewer than 2 seeds the band is NaN (no interval from one run)."""
    returns = np.asarray(returns, float)
    point = iqm(returns, axis=0)
    n = returns.shape[0]
    if n < 2:
        nan = np.full_like(point, math.nan)
        return point, nan, nan.copy()
    idx = np.random.default_rng(seed).integers(0, n, size=(n_resamples, n))
    lo, hi = _percentiles(iqm(returns[idx], axis=1))
    return point, lo, hi


def improvement_share(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of one task estimated from runs ``x`` and ``y``: the Mann-Whitney U of
    ``x`` over ``y`` divided by ``len(x) * len(y)``, a tie counting one half (rliable's
    ``probability_of_improvement`` per task). Leading axes of ``x`` and ``y`` are
    batches (bootstrap resamples): the last axis holds the runs."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    gt = x[..., :, None] > y[..., None, :]
    eq = x[..., :, None] == y[..., None, :]
    return (gt + 0.5 * eq).mean(axis=(-2, -1))


def probability_of_improvement(
    xs: list[np.ndarray], ys: list[np.ndarray], n_resamples: int = N_RESAMPLES, seed: int = 0
) -> tuple[float, float, float]:
    """P(X > Y) over tasks (Agarwal et al. 2021): the mean over tasks of each task's
    :func:`improvement_share` (``xs[k]``, ``ys[k]``: the runs' scores of task ``k``), and
    its 95 % stratified percentile-bootstrap CI: within each task the runs of X and those
    of Y are resampled with replacement, independently. A task with fewer than 2 runs of
    either gives no interval (NaN)."""
    if len(xs) != len(ys) or not xs:
        raise ValueError("probability_of_improvement: one list of runs per task for each")
    point = float(np.mean([improvement_share(x, y) for x, y in zip(xs, ys, strict=True)]))
    if min(len(s) for s in (*xs, *ys)) < 2:
        return point, math.nan, math.nan
    rng = np.random.default_rng(seed)
    shares = np.zeros(n_resamples)
    for x, y in zip(xs, ys, strict=True):
        x, y = np.asarray(x, float), np.asarray(y, float)
        rx = x[rng.integers(0, len(x), size=(n_resamples, len(x)))]
        ry = y[rng.integers(0, len(y), size=(n_resamples, len(y)))]
        shares += improvement_share(rx, ry)
    lo, hi = _percentiles(shares / len(xs))
    return point, float(lo), float(hi)


def mean_ci(
    x: np.ndarray, n_resamples: int = N_RESAMPLES, seed: int = 0
) -> tuple[float, float, float]:
    """The mean of ``x`` and its 95 % percentile-bootstrap CI (``x`` resampled with
    replacement): e.g. a driving row's crash % over its seeds, the seed being the unit
    that is drawn (a seed's episodes are not independent draws of the method). Fewer
    than 2 values give no interval (NaN)."""
    x = np.asarray(x, float)
    point = float(x.mean())
    if len(x) < 2:
        return point, math.nan, math.nan
    idx = np.random.default_rng(seed).integers(0, len(x), size=(n_resamples, len(x)))
    lo, hi = _percentiles(x[idx].mean(axis=1))
    return point, float(lo), float(hi)
