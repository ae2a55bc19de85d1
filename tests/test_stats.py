"""eval.stats: the stratified bootstrap against hand-computed and fully enumerated cases,
determinism, why stratification matters, and its edge cases (one value, NaN, inf)."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from eval.stats import (
    LEVEL,
    N_RESAMPLES,
    SEED,
    BootstrapCI,
    mean_of_means,
    pooled_mean,
    stratified_bootstrap_ci,
)

ROOT = Path(__file__).resolve().parents[1]


def _exact(strata: list[list[float]], statistic, level: float = 0.95) -> tuple[float, float, float]:
    """Exact bootstrap distribution by enumerating every resample of every stratum (each
    equally likely): its inverted-CDF quantiles, and the distance of their CDF steps from the
    quantile levels (how far a Monte Carlo estimate may wander before it picks another atom)."""
    per = [list(itertools.product(s, repeat=len(s))) for s in strata]
    stats = np.array(sorted(float(statistic([np.asarray(c)[None, :] for c in combo])[0])
                            for combo in itertools.product(*per)))
    q = [(1 - level) / 2, (1 + level) / 2]
    lo, hi = np.quantile(stats, q, method="inverted_cdf")
    atoms, counts = np.unique(stats, return_counts=True)
    cdf = np.cumsum(counts) / stats.size
    margin = float(min(abs(c - qq) for c in cdf for qq in q))
    return float(lo), float(hi), margin


def test_hand_computed_two_strata():
    """A = {0, 1}, B = {10}: the mean of means is 5 + mean(A*)/2 with mean(A*) in {0, 0.5, 1}
    w.p. 1/4, 1/2, 1/4, so its 2.5 % and 97.5 % quantiles are 5 and 5.5 exactly."""
    ci = stratified_bootstrap_ci({"a": [0.0, 1.0], "b": [10.0]})
    assert (ci.estimate, ci.low, ci.high) == (5.25, 5.0, 5.5)
    assert (ci.level, ci.n_resamples, ci.seed) == (LEVEL, N_RESAMPLES, SEED) == (0.95, 2000, 0)


@pytest.mark.parametrize("strata, n_resamples", [
    ([[0.0, 1.0, 2.0, 3.0]], 20000),  # 256 resamples; lower CDF step at 5/256 = 0.0195
    ([[0.0, 1.0], [2.0, 10.0]], 2000),  # 4 x 4 joint resamples, the default count
    ([[0.0, 1.0, 5.0], [2.0, 10.0]], 20000),  # 27 x 4
    ([[0.3, 4.0], [1.0, 1.5, 7.0]], 20000),  # 4 x 27, unequal stratum sizes
])
def test_against_the_enumerated_bootstrap_distribution(strata, n_resamples):
    lo, hi, margin = _exact(strata, mean_of_means)
    # the premise: the quantile levels are > 4 Monte Carlo standard deviations from a CDF step
    assert margin > 4 * math.sqrt(0.025 * 0.975 / n_resamples), margin
    ci = stratified_bootstrap_ci(strata, n_resamples=n_resamples)
    assert (ci.low, ci.high) == (lo, hi)
    assert ci.estimate == float(np.mean([np.mean(s) for s in strata]))


def test_stratification_matters():
    """Pooled into one stratum, the units {0, 1, 10} resample freely (all three 10 w.p. 1/27
    > 2.5 %): [0, 10]; stratified, the 10 is in every resample and the two draws from {0, 1}
    sum to 0, 1 or 2 (w.p. 1/4, 1/2, 1/4): (10 + that) / 3, so [10/3, 4]."""
    strat = stratified_bootstrap_ci([[0.0, 1.0], [10.0]], statistic=pooled_mean)
    flat = stratified_bootstrap_ci([[0.0, 1.0, 10.0]], statistic=pooled_mean)
    assert (flat.low, flat.high) == (0.0, 10.0)
    lo, hi, _ = _exact([[0.0, 1.0], [10.0]], pooled_mean)
    assert (strat.low, strat.high) == (lo, hi) == (10 / 3, 4.0)
    assert strat.estimate == flat.estimate == 11 / 3


def test_byte_identical_run_to_run_and_seeded():
    rng = np.random.default_rng(7)
    data = {f"s{i}": rng.lognormal(size=5 + i).tolist() for i in range(3)}
    a, b = stratified_bootstrap_ci(data), stratified_bootstrap_ci(data)
    assert repr(a) == repr(b)
    code = ("import numpy as np; from eval.stats import stratified_bootstrap_ci as f; "
            "r = np.random.default_rng(7); d = {f's{i}': r.lognormal(size=5 + i).tolist() for i in range(3)}; "
            "print(repr(f(d)))")
    other = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert other.stdout.strip() == repr(a)  # another process (another hash seed): the same bytes
    c = stratified_bootstrap_ci(data, seed=1)
    assert (c.low, c.high) != (a.low, a.high) and c.estimate == a.estimate
    assert a.low < a.estimate < a.high


def test_estimate_is_bitwise_the_score():
    """Summation order changes the last bit (the hover paper suite gave 100.26221701611804 in
    one order, ...806 in another): the statistic reduces as np.mean of the per-scenario means
    does, so a degenerate interval (one episode per scenario) is [score, score] exactly."""
    rng = np.random.default_rng(3)
    for n in (5, 9, 17):  # 9 and 17: numpy's pairwise summation of >= 8 terms
        vals = (rng.lognormal(size=n) * 10.0 ** rng.integers(-3, 3, size=n)).tolist()
        score = float(np.mean([float(np.mean([v])) for v in vals]))
        ci = stratified_bootstrap_ci([[v] for v in vals])
        assert ci.estimate == ci.low == ci.high == score


def test_one_value_and_constant_strata():
    assert stratified_bootstrap_ci([[3.5]]) == BootstrapCI(3.5, 3.5, 3.5, 0.95, 2000, 0)
    ci = stratified_bootstrap_ci({"x": [2.0, 2.0, 2.0], "y": [4.0]})
    assert (ci.estimate, ci.low, ci.high) == (3.0, 3.0, 3.0)


def test_inf_kept_nan_refused():
    ci = stratified_bootstrap_ci([[1.0, math.inf]])  # mean(1, 1) w.p. 1/4, else inf
    assert (ci.estimate, ci.low, ci.high) == (math.inf, 1.0, math.inf)
    with pytest.raises(ValueError, match=r"stratum 'b' has NaN"):
        stratified_bootstrap_ci({"a": [1.0], "b": [1.0, math.nan]})
    with pytest.raises(ValueError, match="NaN on some resample"):
        stratified_bootstrap_ci([[math.inf, -math.inf]])


@pytest.mark.parametrize("kwargs, match", [
    (dict(values_by_stratum=[]), "no strata"),
    (dict(values_by_stratum={"a": []}), "stratum 'a' has no values"),
    (dict(values_by_stratum=[[1.0]], n_resamples=0), "n_resamples"),
    (dict(values_by_stratum=[[1.0]], n_resamples=2.5), "n_resamples"),
    (dict(values_by_stratum=[[1.0]], level=95), r"level must be in \(0, 1\)"),
    (dict(values_by_stratum=[[1.0]], statistic=lambda s: np.zeros(3)), "statistic gave 3 values"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        stratified_bootstrap_ci(**kwargs)


def test_overlap_is_closed():
    a = BootstrapCI(1.0, 0.0, 1.0, 0.95, 1, 0)
    assert a.overlaps(BootstrapCI(1.5, 1.0, 2.0, 0.95, 1, 0))
    assert not a.overlaps(BootstrapCI(1.5, 1.0 + 1e-12, 2.0, 0.95, 1, 0))
