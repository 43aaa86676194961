"""Interval estimates for results over missions and seeds: Wilson score intervals of success rates, and the
interquartile mean with its bootstrap interval (Agarwal et al., "Deep RL at the Edge of the Statistical
Precipice", NeurIPS 2021), both from scipy."""

from __future__ import annotations

import math

import numpy as np


def wilson_interval(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a success rate (scipy's): honest near 0 and 100%, where the normal one is not."""
    from scipy.stats import binomtest

    if n == 0:
        return float("nan"), float("nan")
    ci = binomtest(successes, n).proportion_ci(level, method="wilson")
    return float(ci.low), float(ci.high)


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% (Agarwal et al. 2021), trimming 25% at each end."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(x, float), 0.25))


def iqm_interval(x: np.ndarray, level: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the IQM over seeds (scipy.stats.bootstrap; one task per group, so the
    stratified bootstrap of rliable reduces to this); ``nan`` with fewer than 2 values."""
    from scipy.stats import bootstrap

    x = np.asarray(x, float)
    if x.size < 2 or np.all(x == x[0]):
        return (float(x[0]), float(x[0])) if x.size else (math.nan, math.nan)
    res = bootstrap((x,), iqm, confidence_level=level, method="percentile", n_resamples=4000, random_state=seed)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)
