"""Stratified bootstrap confidence intervals for the leaderboard (pure numpy).

The leaderboard's interval of a score is a 95 % percentile bootstrap confidence interval over
the evaluation units (seed x episode for a learned entry with several training seeds, episode
for the others), stratified by scenario, as rliable does it (Agarwal et al. 2021, "Deep
reinforcement learning at the edge of the statistical precipice", stratified bootstrap over
runs per task): each resample draws, within every scenario on its own, as many units as the
scenario has, with replacement; the statistic is recomputed on the resample; the interval is
the ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of the ``n_resamples`` statistics.

Quantiles are the inverted empirical distribution function (``numpy.quantile(...,
method="inverted_cdf")``: the smallest resampled statistic whose empirical CDF reaches q), so
an endpoint is always one of the resampled values: no interpolation, so a ``+inf`` statistic
never turns into NaN, and the exact bootstrap distribution of a tiny data set (all resamples
enumerated) has the same quantiles (tests/test_stats.py).

Determinism: the random generator is ``numpy.random.default_rng(seed)`` with ``seed`` and
``n_resamples`` fixed (:data:`SEED`, :data:`N_RESAMPLES`), and the strata are drawn in the
order given, so every output is byte-identical from run to run.

Non-finite values: NaN is refused (ValueError naming the stratum): the leaderboard never ranks
an entry with a NaN metric or an episode that raised, and gives it no interval. ``+inf`` /
``-inf`` are kept: a resample that contains one has an infinite mean, so an endpoint can be
infinite; a statistic that comes out NaN (``+inf`` and ``-inf`` in one resample) is refused.
The leaderboard's primary metrics are integrals over the part of an episode that ran, so a fall
(an early termination) gives a finite value; falls are ranked through the success rate first.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

N_RESAMPLES = 2000  # fixed: part of the protocol (every interval of the leaderboard)
SEED = 0  # fixed: part of the protocol
LEVEL = 0.95


def mean_of_means(samples: Sequence[np.ndarray]) -> np.ndarray:
    """Mean over strata of each stratum's mean over its last axis: the leaderboard's suite
    score (each scenario weighs the same). Shapes ``(..., n_s)`` -> ``(...)``. Both means
    reduce a contiguous last axis, as ``np.mean`` of a 1-D list does: bitwise the score that
    :func:`eval.leaderboard.rank` computes from the same values in the same order."""
    return np.mean(np.stack([np.mean(s, axis=-1) for s in samples], axis=-1), axis=-1)


def pooled_mean(samples: Sequence[np.ndarray]) -> np.ndarray:
    """Mean over all units of all strata (a stratum weighs its number of units)."""
    return np.mean(np.concatenate(list(samples), axis=-1), axis=-1)


@dataclass(frozen=True)
class BootstrapCI:
    """A point estimate and its percentile bootstrap confidence interval [low, high]."""

    estimate: float
    low: float
    high: float
    level: float
    n_resamples: int
    seed: int

    def overlaps(self, other: BootstrapCI) -> bool:
        """True when the two closed intervals share a point (``low <= other.high`` and back)."""
        return self.low <= other.high and other.low <= self.high


def _strata(values_by_stratum: Mapping[str, Sequence[float]] | Sequence[Sequence[float]]) -> list[np.ndarray]:
    items = list(values_by_stratum.items()) if isinstance(values_by_stratum, Mapping) else list(enumerate(values_by_stratum))
    if not items:
        raise ValueError("stratified_bootstrap_ci: no strata given; give at least one stratum of values")
    out = []
    for name, v in items:
        a = np.asarray(v, dtype=np.float64).ravel()
        if a.size == 0:
            raise ValueError(f"stratified_bootstrap_ci: stratum {name!r} has no values; every stratum needs >= 1")
        if np.isnan(a).any():
            raise ValueError(f"stratified_bootstrap_ci: stratum {name!r} has NaN values ({int(np.isnan(a).sum())} of "
                             f"{a.size}); NaN has no rank: drop or fix them (inf is allowed)")
        out.append(a)
    return out


def stratified_bootstrap_ci(
    values_by_stratum: Mapping[str, Sequence[float]] | Sequence[Sequence[float]],
    statistic: Callable[[Sequence[np.ndarray]], np.ndarray] = mean_of_means,
    n_resamples: int = N_RESAMPLES,
    seed: int = SEED,
    level: float = LEVEL,
) -> BootstrapCI:
    """Percentile bootstrap confidence interval of ``statistic``, resampling units (with
    replacement) within each stratum; see the module docstring.

    ``values_by_stratum``: a mapping (in its order) or a sequence of 1-D value lists, one per
    stratum (the leaderboard: per scenario, the primary metric of every seed x episode unit).
    ``statistic(samples)``: from one array per stratum of shape ``(..., n_s)`` to ``(...)``
    (vectorised over leading axes), e.g. :func:`mean_of_means` (default) or :func:`pooled_mean`.
    """
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, (int, np.integer)) or n_resamples < 1:
        raise ValueError(f"stratified_bootstrap_ci: n_resamples must be an integer >= 1, got {n_resamples!r}")
    if isinstance(level, bool) or not isinstance(level, (int, float)) or not 0.0 < float(level) < 1.0:
        raise ValueError(f"stratified_bootstrap_ci: level must be in (0, 1) (0.95 for 95 %), got {level!r}")
    strata = _strata(values_by_stratum)
    rng = np.random.default_rng(seed)
    resampled = [s[rng.integers(0, s.size, size=(int(n_resamples), s.size))] for s in strata]
    with np.errstate(invalid="ignore"):
        boot = np.asarray(statistic(resampled), dtype=np.float64).reshape(-1)
        est = float(np.asarray(statistic([s[None, :] for s in strata]), dtype=np.float64).reshape(-1)[0])
    if boot.size != n_resamples:
        raise ValueError(f"stratified_bootstrap_ci: statistic gave {boot.size} values for {n_resamples} resamples; "
                         "it must reduce the last axis of each stratum's (n_resamples, n_s) array")
    if np.isnan(boot).any() or np.isnan(est):
        raise ValueError("stratified_bootstrap_ci: the statistic is NaN on some resample (+inf and -inf mixed?)")
    lo, hi = np.quantile(boot, [(1.0 - level) / 2.0, (1.0 + level) / 2.0], method="inverted_cdf")
    return BootstrapCI(est, float(lo), float(hi), float(level), int(n_resamples), int(seed))
