"""Statistics over seeds, as Agarwal et al. (2021, "Deep RL at the edge of the statistical
precipice") recommend, computed with their library ``rliable``:

- the mean and the interquartile mean (IQM: the mean of the middle 50 % of runs, ``scipy``'s
  25 % trimmed mean) of a score over runs;
- 95 % confidence intervals from the stratified percentile bootstrap (runs resampled with
  replacement within each task);
- the probability of improvement P(X > Y): the chance that a run of method X scores higher than a
  run of method Y (ties count a half), with its bootstrap CI.

Scores are arrays ``[runs, tasks]``; the report uses one task at a time, so the bootstrap
resamples seeds. With 3 seeds the intervals are wide: that is the honest width.
"""

from __future__ import annotations

import contextlib
import warnings
from dataclasses import dataclass

import numpy as np

REPS = 2000  # bootstrap resamples (rliable's default is 50,000; 2,000 keep a report to seconds)


@dataclass
class Estimate:
    mean: float
    iqm: float
    mean_ci: tuple[float, float]
    iqm_ci: tuple[float, float]
    n: int


@contextlib.contextmanager
def _numpy_seeded(seed: int):
    """Seed NumPy's global generator for one rliable call, then restore it: some of the
    bootstrap draws from it despite ``random_state``, which made an interval depend on the calls
    before it."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


def _rliable():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from rliable import library, metrics
    return library, metrics


def estimate(scores: np.ndarray, reps: int = REPS, seed: int = 0) -> Estimate:
    """Mean and IQM of ``scores`` (one value per run) with stratified-bootstrap 95 % CIs."""
    library, metrics = _rliable()
    x = np.asarray(scores, dtype=float).reshape(-1, 1)
    if x.shape[0] == 0:
        nan = float("nan")
        return Estimate(nan, nan, (nan, nan), (nan, nan), 0)

    def both(s: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_mean(s), metrics.aggregate_iqm(s)])

    with warnings.catch_warnings(), _numpy_seeded(seed):
        warnings.simplefilter("ignore")
        point, ci = library.get_interval_estimates(
            {"x": x}, both, reps=reps, random_state=np.random.RandomState(seed)
        )
    (mean, iqm), interval = point["x"], ci["x"]
    return Estimate(
        float(mean),
        float(iqm),
        (float(interval[0, 0]), float(interval[1, 0])),
        (float(interval[0, 1]), float(interval[1, 1])),
        x.shape[0],
    )


def improvement(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """P(X > Y) averaged over tasks, for arrays ``[runs, tasks]``: the fraction of (run of X,
    run of Y) pairs where X scores higher, ties counting a half.

    The same value as ``rliable.metrics.probability_of_improvement`` (the Mann-Whitney U of X
    over Y divided by the number of pairs, 0.5 for identical arrays), counted directly instead of
    through ``scipy.stats.mannwhitneyu``: the bootstrap calls it once per resample, and the
    SciPy test costs about ten times the rest of a resample (``benchmarks/bench_report_stats.py``).
    """
    x = np.asarray(scores_x, dtype=float)
    y = np.asarray(scores_y, dtype=float)
    above = (x[:, None, :] > y[None, :, :]).sum(axis=(0, 1))
    ties = (x[:, None, :] == y[None, :, :]).sum(axis=(0, 1))
    return float(np.mean((above + 0.5 * ties) / (x.shape[0] * y.shape[0])))


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, reps: int = REPS, seed: int = 0
) -> tuple[float, tuple[float, float]]:
    """P(X > Y) over runs of X and Y (one task), with its stratified-bootstrap 95 % CI
    (rliable's bootstrap, :func:`improvement` on each resample)."""
    library, _ = _rliable()
    a = np.asarray(x, dtype=float).reshape(-1, 1)
    b = np.asarray(y, dtype=float).reshape(-1, 1)
    with warnings.catch_warnings(), _numpy_seeded(seed):
        warnings.simplefilter("ignore")
        point, ci = library.get_interval_estimates(
            {"p": [a, b]},
            improvement,
            reps=reps,
            random_state=np.random.RandomState(seed),
        )
    interval = np.asarray(ci["p"]).reshape(-1)
    return float(np.asarray(point["p"]).reshape(-1)[0]), (float(interval[0]), float(interval[-1]))


def first_reaching(steps: np.ndarray, values: np.ndarray, threshold: float) -> float | None:
    """The first frames at which ``values >= threshold`` (None: never; a censored observation)."""
    hits = np.flatnonzero(np.asarray(values) >= threshold)
    return float(np.asarray(steps)[hits[0]]) if hits.size else None


def bootstrap_band(
    curves: np.ndarray, reps: int = REPS, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs at each point of ``curves [runs, points]`` and its 95 % percentile-bootstrap
    band (runs resampled with replacement)."""
    rng = np.random.RandomState(seed)
    curves = np.asarray(curves, dtype=float)
    idx = rng.randint(0, curves.shape[0], size=(reps, curves.shape[0]))
    means = curves[idx].mean(axis=1)
    return curves.mean(0), np.percentile(means, 2.5, axis=0), np.percentile(means, 97.5, axis=0)
